"""Free-form sentences a person types -> (pick phrase, place phrase): the grammar of relevancy/sentences.py.

Each row is a sentence and the phrases a reader expects; they are written by hand, not computed.
Templates are tried first (``parse_instruction(..., fallback="free-form")``), as the playground does.
"""
import pytest

from gem_lite.relevancy.language import parse_instruction
from gem_lite.relevancy.sentences import SentenceError, noun_phrase, parse_sentence, singular

PARAPHRASES = [  # sentence, pick phrase, place phrase
 ("put the red cube into the blue bowl", "red block", "blue bowl"),
 ("place every red block inside the green bowl", "red block", "green bowl"),
 ("put the blue block in the bowl that is yellow", "blue block", "yellow bowl"),
 ("Put the red blocks in a green bowl.", "red block", "green bowl"),
 ("move the green block to the red bowl", "green block", "red bowl"),
 ("drop the yellow block into the blue bowl", "yellow block", "blue bowl"),
 ("set the blue cube on the green bowl", "blue cube" if False else "blue block", "green bowl"),
 ("please put all the red blocks in the brown bowl", "red block", "brown bowl"),
 ("could you place each gray cube into a cyan bowl?", "gray block", "cyan bowl"),
 ("pick up the red block and drop it in a blue bowl", "red block", "blue bowl"),
 ("pick the red block and place it in the green bowl", "red block", "green bowl"),
 ("pick up all of the blue cubes and put them into the yellow bowl", "blue block", "yellow bowl"),
 ("put the grey block in the violet bowl", "gray block", "purple bowl"),
 ("put the red block in the yellow-coloured bowl", "red block", "yellow bowl"),
 ("put the red block in the bowl coloured yellow", "red block", "yellow bowl"),
 ("put the block that is red in the bowl that is green", "red block", "green bowl"),
 ("transfer the white blocks to the pink bowl", "white block", "pink bowl"),
 ("Bring the orange cube to the purple bowl!", "orange block", "purple bowl"),
 ("put the red block on the lightest brown block", "red block", "lightest brown block"),
 ("stack the green block on top of the middle brown block", "green block", "middle brown block"),
 ("place the blue block onto the darkest brown block", "blue block", "darkest brown block"),
 ("put the yellow cube on the red block", "yellow block", "red block"),
 ("stack the red block onto the green block", "red block", "green block"),
 ("move the red ring to the middle of the stand", "red ring", "middle of the stand"),
 ("move the blue ring onto the lighter brown side", "blue ring", "lighter brown side"),
 ("put the green ring on the darker brown side", "green ring", "darker brown side"),
 ("take the red donut to the middle of the stand", "red ring", "middle of the stand"),
 ("pack all the red and blue blocks into the brown box", "red and blue block", "brown box"),
 ("pack the red and blue cubes in the brown container", "red and blue block", "brown box"),
 ("put the red blocks into the brown crate", "red block", "brown box"),
 ("load the green and yellow blocks into the box", "green and yellow block", "box"),
 ("put the red letter r shape in the left letter r shape hole", "red letter r shape", "left letter r shape hole"),
 ("place the blue star in the star hole", "blue star", "star hole"),
 ("insert the green triangle into the top triangle hole", "green triangle", "top triangle hole"),
 ("put the yellow heart in the heart slot", "yellow heart", "heart hole"),
 ("pack the star in the brown box", "star", "brown box"),
 ("put the hexagon into the brown box", "hexagon", "brown box"),
 ("place the letter e shape inside the brown container", "letter e shape", "brown box"),
 ("drop the plus in the box", "plus", "box"),
 ("push the pile of red blocks into the green square", "red block", "green square"),
 ("push the red blocks to the green square", "red block", "green square"),
 ("push the pile of blue cubes towards the yellow square", "blue block", "yellow square"),
 ("move the pile of red blocks into the square that is green", "red block", "green square"),
 ("pick the red mug by its handle and place it in the brown box", "red mug", "brown box"),
 ("put the red mug in the brown box", "red mug", "brown box"),
 ("pick up the blue cup by the handle and drop it into the box", "blue mug", "box"),
 ("place the green mug inside the brown bin", "green mug", "brown box"),
 ("grab the yellow mug and put it in the brown box", "yellow mug", "brown box"),
 ("move the rope to the green square", "rope", "green square"),
 ("put the red block at the blue bowl", "red block", "blue bowl"),
 ("place the cyan block within the red bowl", "cyan block", "red bowl"),
 ("put both red blocks in the blue bowl", "red block", "blue bowl"),
 ("put the two red blocks in the blue bowl", "red block", "blue bowl"),
 ("please, put the red block in the blue bowl", "red block", "blue bowl"),
 ("Put   the RED block   IN the Blue bowl", "red block", "blue bowl"),
 ("put one of the red blocks in a blue bowl", "red block", "blue bowl"),
 ("put the red block in the blue dish", "red block", "blue bowl"),
 ("slide the red block into the blue bowl", "red block", "blue bowl"),
 ("pick up the green block, then put it on the lightest brown block", "green block", "lightest brown block"),
 ("carry the white block to the orange bowl", "white block", "orange bowl"),
 ("put every block that is blue into the bowl that is red", "blue block", "red bowl"),
 ("kindly move all blue blocks into a yellow bowl", "blue block", "yellow bowl"),
]

REFUSED = [  # not a pick-and-place instruction, or one with a part missing
 "", "   ", "hello there", "what is the red block?", "put the red block", "put in the blue bowl",
 "red block blue bowl", "pur the red block in the blue bowl", "put the red block in the", "put it in the bowl",
 "pick the red block", "pick up the red block and drop it", "zorp", "the red block goes in the bowl",
 "put the red block inot the bowl", "please", "stack", "pick up the block and put it over there pls",
 "move the red block", "place the red block nowhere",
]


@pytest.mark.parametrize("text,pick,place", PARAPHRASES)
def test_paraphrase_reads_as_the_expected_phrases(text, pick, place):
    goals = parse_instruction(text, fallback="free-form")
    assert (goals.pick, goals.place) == (pick, place)


@pytest.mark.parametrize("text", REFUSED)
def test_sentence_without_a_pick_and_place_is_refused_with_the_forms(text):
    with pytest.raises(ValueError) as err:  # SentenceError is a ValueError, as is the empty-input error
        parse_instruction(text, fallback="free-form")
    msg = str(err.value)
    assert "cannot parse" in msg or "empty instruction" in msg
    assert "e.g." in msg or "such as" in msg  # every refusal shows an example of what works


def test_table_sizes():
    assert len(PARAPHRASES) >= 60 and len(REFUSED) >= 20
    assert len({t for t, *_ in PARAPHRASES}) == len(PARAPHRASES)


@pytest.mark.parametrize("text,typo,word", [
    ("pur the red block in the blue bowl", "pur", "put"),
    ("put the red block inot the bowl", "inot", "into"),
    ("plaec the red block on the green block", "plaec", "place"),
])
def test_a_typo_gets_a_did_you_mean(text, typo, word):
    with pytest.raises(SentenceError, match=f"Did you mean '{word}' instead of '{typo}'"):
        parse_sentence(text)


def test_no_suggestion_for_a_word_of_the_grammar():
    """Mutation control for the suggestion: a correctly spelt verb must not be 'corrected'."""
    with pytest.raises(SentenceError) as err:
        parse_sentence("put in the blue bowl")
    assert "Did you mean" not in str(err.value) and "pick object is missing" in str(err.value)


def test_templates_win_over_the_grammar():
    """The benchmark's own wording keeps its template's phrases (pile -> its blocks, mug -> the mug)."""
    goals = parse_instruction("push the pile of red blocks into the green square", fallback="free-form")
    assert (goals.task, goals.pick) == ("separating-piles", "red block")
    assert parse_instruction("put the red cube into the blue bowl", fallback="free-form").task == "free-form"


def test_benchmark_parsing_stays_strict():
    """Without the free-form fallback a sentence of no template is an error (training data must not
    silently accept another task's instruction)."""
    with pytest.raises(ValueError, match="expected one of these forms"):
        parse_instruction("put the red cube into the blue bowl")


@pytest.mark.parametrize("word,one", [("blocks", "block"), ("boxes", "box"), ("bowls", "bowl"), ("plus", "plus"),
                                      ("glass", "glass"), ("block", "block"), ("pennies", "penny")])
def test_singular(word, one):
    assert singular(word) == one


@pytest.mark.parametrize("words,phrase", [("all of the red cubes", "red block"),
                                          ("the bowl which is yellow", "yellow bowl"),
                                          ("the bowls that are yellow", "yellow bowl"),
                                          ("the bowl in yellow", "yellow bowl"),
                                          ("the middle of the stand", "middle of the stand"),
                                          ("the red mug by its handle", "red mug")])
def test_noun_phrase(words, phrase):
    assert noun_phrase(words) == phrase
