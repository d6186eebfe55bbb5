"""Instruction -> (pick phrase l^p, place phrase l^q), the two language goals of paper Sec. III-A.

Table-driven: each task's template (``perception.instructions.TEMPLATES``, the one the task itself
formats) has a regular expression and two format strings that build the phrases CLIP is asked about.

Phrase choices (why not the raw template words):
- Singular nouns and "colour + noun": "put the red blocks in a blue bowl" gives pick "red block",
  place "blue bowl". The bundled tiny-sim CLIP was trained on captions like "a red block", so the
  plural "blocks" and the article-free template fragment are words/forms it has seldom or never
  seen; real CLIP also scores a single-object noun phrase better than a sentence fragment.
- Mug task: pick phrase "red mug", not "red mug handle"; where on the mug to grasp is the pick
  model's job, relevancy only has to find the object.
- Articles and verbs are dropped ("put", "the", "in a"): they carry no location information and
  only dilute the text embedding.
Unparsable instructions raise ``InputError`` (a ValueError) listing the expected forms. What a person types goes
through ``fallback="free-form"``: a sentence no template matches is read by the small grammar of
``relevancy/sentences.py`` ("place every red cube inside the green bowl" -> "red block", "green
bowl"). ``fallback="sentence"`` instead uses the whole sentence as both phrases (the escape hatch
for anything else, e.g. in a notebook with real CLIP). Benchmark code keeps the default "error":
an instruction of another task must not pass as free-form.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import InputError
from ..perception.instructions import TEMPLATES
from .sentences import SentenceError, noun_phrase, parse_sentence, singular


@dataclass(frozen=True)
class Goals:
    """The parsed instruction. pick / place: the phrases scored by CLIP; task: the matched template."""

    pick: str
    place: str
    task: str
    instruction: str


def _singular(words: str) -> str:
    """'blocks' -> 'block', 'red and blue blocks' -> 'red and blue block' (last word only)."""
    *rest, last = words.split(" ")
    return " ".join([*rest, singular(last)])


_COMPILED = tuple((t, re.compile(t.pattern + r"$")) for t in TEMPLATES)


def normalise_instruction(text: str) -> str:
    """Lower case, single spaces, no trailing full stop."""
    return re.sub(r"\s+", " ", text.strip().lower()).rstrip(".!").strip()


def _squash(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


def expected_forms() -> str:
    """Every template, one per line (used in the parser's error message)."""
    return "\n".join(f"  {t.task}: {t.form!r}" for t in TEMPLATES)


def parse_instruction(instruction: str, task: str | None = None, fallback: str = "error") -> Goals:
    """Parse an instruction into its pick and place phrases.

    task: restrict matching to this task's template, by registry name with or without its variant
    ("put-block-in-bowl" or "put-block-in-bowl-seen-colors"; None: try every template in order).
    fallback: what happens when no template matches. "error" raises InputError; "free-form" reads
    the sentence with ``sentences.parse_sentence`` (task "free-form"; its ``SentenceError``, an
    InputError, lists the accepted forms); "sentence" returns the whole (normalised) sentence as
    both phrases.
    """
    if not isinstance(instruction, str) or not instruction.strip():
        raise InputError("empty instruction: give a sentence such as 'put the red blocks in a blue bowl'")
    if fallback not in ("error", "free-form", "sentence"):
        raise InputError(f"fallback must be 'error', 'free-form' or 'sentence', got {fallback!r}")
    text = normalise_instruction(instruction)
    candidates = [(t, rx) for t, rx in _COMPILED if task is None or task == t.task or task.startswith(t.task + "-")]
    if task is not None and not candidates:
        raise InputError(f"no instruction template for task {task!r}; known: {[t.task for t in TEMPLATES]}")
    for template, rx in candidates:
        match = rx.match(text)
        if match:
            groups = match.groupdict()  # not stripped: "{loc}{obj}" relies on loc's own space
            pick = _singular(_squash(template.pick.format(**groups)))
            place = _squash(template.place.format(**groups))
            if fallback == "free-form":  # a person's words in a template's frame: "grey" -> "gray", "cube" -> "block"
                pick, place = noun_phrase(pick), noun_phrase(place)
            return Goals(pick, place, template.task, text)
    if fallback == "free-form":
        try:
            pick, place = parse_sentence(instruction)
        except SentenceError as err:
            raise SentenceError(f"{err}\nor a task's own form:\n{expected_forms()}") from None
        return Goals(pick, place, "free-form", text)
    if fallback == "sentence":
        return Goals(text, text, "free-form", text)
    forms = expected_forms() if task is None else f"  {task}: {candidates[0][0].form!r}"
    raise InputError(f"cannot parse instruction {instruction!r}; expected one of these forms:\n{forms}")
