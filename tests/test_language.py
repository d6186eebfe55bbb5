"""Instruction parsing into (pick phrase, place phrase): one row per task template."""
import re

import pytest

from gem_lite.perception.instructions import TEMPLATES
from gem_lite.relevancy.language import parse_instruction
from gem_lite.sim.tasks import ALL_TASKS

CASES = [  # instruction, task, pick phrase, place phrase
    ("put the red blocks in a blue bowl", "put-block-in-bowl", "red block", "blue bowl"),
    ("Put the  Gray blocks in a green bowl.", "put-block-in-bowl", "gray block", "green bowl"),
    ("put the red block on the lightest brown block", "stack-block-pyramid-seq", "red block", "lightest brown block"),
    ("put the blue block on the middle of the stand", "stack-block-pyramid-seq", "blue block", "middle of the stand"),
    ("move the gray ring to the lighter brown side", "towers-of-hanoi-seq", "gray ring", "lighter brown side"),
    ("pack all the blue and yellow blocks into the brown box", "packing-boxes-pairs", "blue and yellow block",
     "brown box"),
    ("put the red letter R shape in the letter R shape hole", "assembling-kits-seq", "red letter r shape",
     "letter r shape hole"),
    ("put the green ring in the second ring hole", "assembling-kits-seq", "green ring", "second ring hole"),
    ("pack the yellow star in the brown box", "packing-shapes", "yellow star", "brown box"),
    ("push the pile of blue blocks into the green square", "separating-piles", "blue block", "green square"),
    ("align the rope from front left tip to front right tip", "align-rope", "rope",
     "front left tip to front right tip"),
    ("pick the red mug by its handle and place it in the brown box", "pick-object-part-in-box", "red mug",
     "brown box"),
    ("pick the letter E shape and place it into the brown box", "novel-object-in-box", "letter e shape", "brown box"),
    ("pick the ring and place it into the brown box", "novel-object-in-box", "ring", "brown box"),
]
SHARED_FORMS = [  # templates that repeat an earlier form: read as the earlier task unless the task is named
    ("pick the red mug by its handle and place it in the brown box", "spatial-mug-in-box-rotations-n6-s0",
     "red mug", "brown box"),
]


@pytest.mark.parametrize("text,task,pick,place", SHARED_FORMS)
def test_a_shared_form_parses_for_its_named_task(text, task, pick, place):
    goals = parse_instruction(text, task=task)
    assert (goals.pick, goals.place) == (pick, place) and task.startswith(goals.task)


@pytest.mark.parametrize("text,task,pick,place", CASES)
def test_every_template_parses(text, task, pick, place):
    goals = parse_instruction(text)
    assert (goals.task, goals.pick, goals.place) == (task, pick, place)
    assert parse_instruction(text, task=task).pick == pick  # restricting to the right task agrees


def test_every_template_has_a_test_row():
    shared = {next(t.task for t in TEMPLATES if c[1].startswith(t.task + "-")) for c in SHARED_FORMS}
    assert {t.task for t in TEMPLATES} == {c[1] for c in CASES} | shared


def test_the_templates_are_the_tasks_own():
    """One table for tasks and parser: keyed by registry name, each task formats its own template,
    and what a task writes parses back under its own name (every field filled with 'red')."""
    assert {t.task for t in TEMPLATES} == set(ALL_TASKS)
    for t in TEMPLATES:
        assert ALL_TASKS[t.task].template == t.form
        fields = {name: "red" for name in re.findall(r"\?P<(\w+)>", t.pattern)}
        assert parse_instruction(t.form.format(**fields), task=t.task).task == t.task


@pytest.mark.parametrize("text", ["", "   ", None])
def test_empty_instruction_is_a_clear_error(text):
    with pytest.raises(ValueError, match="empty instruction"):
        parse_instruction(text)


def test_unparsable_instruction_lists_the_expected_forms():
    with pytest.raises(ValueError) as err:
        parse_instruction("dance with the red block")
    msg = str(err.value)
    assert "expected one of these forms" in msg
    assert "put the {pick} blocks in a {place} bowl" in msg and "align the rope from {direction}" in msg


def test_wrong_task_restriction_fails_and_names_that_form():
    with pytest.raises(ValueError, match="move the {obj} ring"):
        parse_instruction("put the red blocks in a blue bowl", task="towers-of-hanoi-seq")
    with pytest.raises(ValueError, match="no instruction template for task"):
        parse_instruction("put the red blocks in a blue bowl", task="no-such-task")


def test_sentence_fallback_uses_the_whole_sentence_for_both():
    goals = parse_instruction("Grab the banana.", fallback="sentence")
    assert (goals.pick, goals.place, goals.task) == ("grab the banana", "grab the banana", "free-form")


def test_task_restriction_accepts_registry_names_with_variants():
    goals = parse_instruction("put the red blocks in a blue bowl", "put-block-in-bowl-unseen-colors")
    assert (goals.pick, goals.place, goals.task) == ("red block", "blue bowl", "put-block-in-bowl")
    with pytest.raises(ValueError):
        parse_instruction("put the red blocks in a blue bowl", "put-block-in-bowlish")
