"""Free-form pick-and-place sentences -> (pick phrase, place phrase): what a person types.

The task templates (``language.parse_instruction``) read the benchmark's own wording exactly; this
module reads the sentences a person writes instead, with a small grammar:

    [please] VERB PICK PREP PLACE                     "place every red cube inside the green bowl"
    [please] pick [up] PICK and VERB (it|them) PREP PLACE
                                                      "pick up the red block and drop it in a blue bowl"

- VERB: one of ``VERBS`` ("put", "place", "move", "drop", "set", "pack", "stack", "push", ...).
- PREP: one of ``PREPOSITIONS`` (longest first, so "on top of" wins over "on").
- PICK, PLACE: noun phrases. Articles and quantifiers ("the", "a", "every", "all (of) the", "each")
  are dropped, plurals become singular, ``SYNONYMS`` map a person's word onto the kit's ("cube" ->
  "block"), and a colour given after the noun moves in front of it ("the bowl that is yellow",
  "the bowl coloured yellow", "the yellow-coloured bowl" -> "yellow bowl").

The result is the phrase form the bundled CLIP was trained on ("red block", "yellow bowl"); see the
phrase choices in ``language``. Anything else raises ``SentenceError`` with the accepted forms and,
when a word is one typo away from a word of the grammar, a "did you mean" suggestion.
"""
from __future__ import annotations

import difflib
import re

from ..errors import InputError

VERBS = ("put", "place", "move", "drop", "set", "pack", "stack", "push", "bring", "carry", "transfer",
         "take", "lay", "slide", "insert", "load", "position", "get")
"""Verbs that start a one-clause instruction (VERB PICK PREP PLACE)."""

SECOND_VERBS = ("put", "place", "move", "drop", "set", "pack", "stack", "push", "bring", "carry",
                "lay", "insert", "load", "position", "leave")
"""Verbs of the second clause of "pick PICK and VERB it PREP PLACE"."""

PREPOSITIONS = ("on top of", "inside of", "into", "inside", "onto", "on", "in", "to", "towards",
                "toward", "at", "over", "within", "atop")
"""Words that separate the pick from the place phrase; tried longest first."""

DETERMINERS = ("all of the", "each of the", "every one of the", "one of the", "all the", "both the",
               "the", "a", "an", "every", "all", "each", "any", "some", "both", "one", "two", "three", "four")
"""Articles and quantifiers dropped from the front of a noun phrase (longest first)."""

POLITE = ("please", "could you", "can you", "would you", "will you", "kindly", "now", "go ahead and",
          "i want you to", "i would like you to", "you should", "try to")
"""Politeness dropped from the front of a sentence."""

SYNONYMS: dict[str, str] = {
    # objects a person names -> the kit's words
    "cube": "block", "brick": "block",
    "container": "box", "crate": "box", "bin": "box", "carton": "box", "basket": "box",
    "dish": "bowl", "basin": "bowl",
    "cup": "mug", "teacup": "mug",
    "donut": "ring", "doughnut": "ring", "disc": "ring", "disk": "ring",
    "slot": "hole", "cutout": "hole", "cut-out": "hole",
    "cord": "rope", "string": "rope", "cable": "rope",
    "heap": "pile",
    # colours
    "grey": "gray", "violet": "purple", "magenta": "pink", "teal": "cyan", "turquoise": "cyan",
}
"""A person's word -> the kit's word. Plurals of either side are handled by ``singular``."""

COLOURS = ("blue", "red", "green", "orange", "yellow", "purple", "pink", "cyan", "brown", "white", "gray")
"""The palette's colour names (sim/colors.py); a colour after the noun moves before it."""

_PLURALS = (("boxes", "box"), ("ches", "ch"), ("shes", "sh"), ("ies", "y"), ("ses", "s"))
_NOT_PLURAL = {"glass", "grass", "plus", "bus", "lotus", "this", "its", "is", "was", "cross", "canvas"}


_NOT_AN_OBJECT = {"it", "them", "this", "that", "these", "those", "there", "here", "somewhere",
                  "anywhere", "nowhere", "pls", "please", "over", "now"}


class SentenceError(InputError):
    """A sentence this grammar cannot read; the message lists the accepted forms."""


def singular(word: str) -> str:
    """'blocks' -> 'block', 'boxes' -> 'box', 'bowl' -> 'bowl' (English plural rules the kit needs)."""
    if word in _NOT_PLURAL or len(word) < 4 or not word.endswith("s") or word.endswith("ss"):
        return word
    for plural, one in _PLURALS:
        if word.endswith(plural):
            return word[: -len(plural)] + one
    return word[:-1]


def _normalise(text: str) -> str:
    text = text.lower().replace("’", "'")
    text = re.sub(r"[,;:!?\"]|\.(?=\s|$)", " ", text)
    text = re.sub(r"\s+", " ", text).strip()
    changed = True
    while changed:  # "please could you ..." -> "..."
        changed = False
        for phrase in POLITE:
            if text.startswith(phrase + " "):
                text, changed = text[len(phrase) + 1:], True
    return text


def _strip_front(words: str, options: tuple[str, ...]) -> str:
    for option in options:
        if words == option:
            return ""
        if words.startswith(option + " "):
            return words[len(option) + 1:]
    return words


def noun_phrase(words: str) -> str:
    """A person's noun phrase -> the kit's phrase: 'all of the red cubes' -> 'red block',
    'the bowl that is yellow' -> 'yellow bowl', 'the yellow-coloured bowl' -> 'yellow bowl'."""
    words, before = words.strip(), None
    while words != before:  # "the two red blocks": both words go
        before, words = words, _strip_front(words, DETERMINERS)
    words = re.sub(r" by (?:its|the|their) \w+$", "", words)  # "mug by its handle": the part is the pick model's job
    words = re.sub(r"^(?:pile|heap|stack) of ", "", words)  # a pile is named by its blocks, as in the task's template
    # a trailing colour moves before the noun: "bowl that is yellow", "bowls that are yellow",
    # "bowl coloured yellow", "bowl in yellow", "bowl of yellow colour"
    match = re.fullmatch(r"(?P<noun>.+?) (?:(?:that|which) (?:is|are) |colou?red |in |of )(?:the )?"
                         r"(?:colou?r )?(?P<colour>\w+)(?: colou?r)?", words)
    if match and SYNONYMS.get(match["colour"], match["colour"]) in COLOURS:
        words = f"{match['colour']} {match['noun']}"
    words = re.sub(r"\b(\w+)[- ]colou?red\b", r"\1", words)  # "yellow-coloured bowl" -> "yellow bowl"
    out = []
    for word in words.split():
        one = singular(SYNONYMS.get(word, word))
        out.append(SYNONYMS.get(one, one))
    return " ".join(out)


def _split_at_preposition(rest: str) -> tuple[str, str] | None:
    """'the red block on top of the green block' -> ('the red block', 'the green block')."""
    best = None
    for prep in PREPOSITIONS:
        match = re.search(rf"(?:^| ){re.escape(prep)} ", rest)
        if match and (best is None or match.start() < best[0]):
            best = (match.start(), match.end())
    if best is None:
        return None
    return rest[: best[0]].strip(), rest[best[1]:].strip()


def forms() -> str:
    """The accepted sentence forms, for error messages."""
    return ("  VERB PICK PREP PLACE, e.g. 'place every red cube inside the green bowl'\n"
            "  pick [up] PICK and VERB it PREP PLACE, e.g. 'pick up the red block and drop it in a blue bowl'\n"
            f"  VERB: {', '.join(VERBS)}\n  PREP: {', '.join(PREPOSITIONS)}")


_GRAMMAR = sorted(set(VERBS) | {"pick"} | {w for p in PREPOSITIONS for w in p.split()})


def _suggest(words: str) -> str:
    """' Did you mean ...?' for the first word one typo away from a word of the grammar, else ''."""
    for word in words.split():
        close = difflib.get_close_matches(word, _GRAMMAR, n=1, cutoff=0.6)
        if close and word not in _GRAMMAR and len(word) >= 2:
            return f" Did you mean {close[0]!r} instead of {word!r}?"
    return ""


def parse_sentence(text: str) -> tuple[str, str]:
    """(pick phrase, place phrase) of a free-form sentence; ``SentenceError`` when it has no such form."""
    sentence = _normalise(text)
    if not sentence:
        raise SentenceError("empty instruction: type a sentence such as 'put the red block in the blue bowl'")
    pick_and = re.fullmatch(r"(?:pick|grab|take|lift)(?: up)? (?P<pick>.+?),? (?:and )?(?:then )?"
                            rf"(?:{'|'.join(SECOND_VERBS)}) (?:it|them|that|those|this|these)(?: down)? (?P<rest>.+)",
                            sentence)
    if pick_and:
        pick_words, place_part = pick_and["pick"], pick_and["rest"]
        prep = next((p for p in PREPOSITIONS if place_part.startswith(p + " ")), None)
        if prep is None:
            raise SentenceError(f"cannot parse {text!r}: after 'it' comes where it goes "
                                f"({', '.join(PREPOSITIONS)} ...), e.g. '... and place it in the brown box'")
        place_words = place_part[len(prep) + 1:]
    else:
        first, _, rest = sentence.partition(" ")
        if first == "pick" and rest.startswith("up "):
            first, rest = "pick up", rest[3:]
        if first not in VERBS and first != "pick up":
            if first in ("pick", "grab", "take", "lift"):
                raise SentenceError(f"cannot parse {text!r}: say where it goes, e.g. 'pick up the red block "
                                    f"and place it in the blue bowl'.\nAccepted forms:\n{forms()}")
            hint = _suggest(first)
            raise SentenceError(f"cannot parse {text!r}: it should start with a verb such as 'put' or 'place'."
                                f"{hint}\nAccepted forms:\n{forms()}")
        split = _split_at_preposition(rest)
        if split is None:
            hints = _suggest(rest)
            raise SentenceError(f"cannot parse {text!r}: say where the object goes with a preposition "
                                f"({', '.join(PREPOSITIONS)}).{hints}\nAccepted forms:\n{forms()}")
        pick_words, place_words = split
    pick, place = noun_phrase(pick_words), noun_phrase(place_words)
    for role, phrase, words in (("pick", pick, pick_words), ("place", place, place_words)):
        if not phrase or set(phrase.split()) <= _NOT_AN_OBJECT:
            raise SentenceError(f"cannot parse {text!r}: the {role} object is missing (got {words!r}); "
                                f"name it, e.g. 'the red block'.\nAccepted forms:\n{forms()}")
    return pick, place


def names(phrase: str, label: str) -> bool:
    """Does ``phrase`` name an object the scene labels ``label`` (``Environment.register``)?

    Every word of the phrase must be a word of the label, after ``noun_phrase``; a list of colours
    names each: "red and blue block" names a "red block" and a "blue block". Case is ignored.
    """
    words = noun_phrase(phrase.lower()).split(" and ")
    *colours, last = words
    last_words = last.split()
    candidates = [last_words] + [[c, *last_words[1:]] for c in colours]
    have = set(label.lower().split())
    return any(set(c) <= have for c in candidates)
