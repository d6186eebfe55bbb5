"""What the agent is told: every task's instruction template, in one table.

The tasks (``gem_lite.sim.tasks``) format their instructions from ``form``; the parser
(``gem_lite.relevancy.language``) reads ``pattern`` and the two phrase formats to turn an
instruction back into the pick phrase l^p and the place phrase l^q of paper Sec. III-A. The table
sits here, below both, so that neither imports the other.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Template:
    """One task's instruction. task: the registry name (``sim.tasks.TASKS``); form: the benchmark's
    wording as a ``str.format`` string (the task fills it in); pattern: a regular expression with
    named groups that also accepts the form's small variants (plural, article); pick / place: format
    strings of the phrases CLIP is asked about, filled from the groups (``relevancy.language``)."""

    task: str
    form: str
    pattern: str
    pick: str
    place: str


TEMPLATES: tuple[Template, ...] = (
    Template("put-block-in-bowl", "put the {pick} blocks in a {place} bowl",
             r"put the (?P<pick>.+?) blocks? in (?:a|the) (?P<place>.+?) bowls?", "{pick} block", "{place} bowl"),
    Template("stack-block-pyramid-seq", "put the {pick} block on {place}",
             r"put the (?P<pick>.+?) blocks? on (?:the )?(?P<place>.+)", "{pick} block", "{place}"),
    Template("towers-of-hanoi-seq", "move the {obj} ring to the {loc}",
             r"move the (?P<obj>.+?) ring to (?:the )?(?P<loc>.+)", "{obj} ring", "{loc}"),
    Template("packing-boxes-pairs", "pack all the {colors} blocks into the brown box",
             r"pack all the (?P<colors>.+?) blocks? into the (?P<box>brown) box", "{colors} block", "{box} box"),
    Template("assembling-kits-seq", "put the {color} {obj} in the {loc}{obj} hole",
             r"put the (?P<color>\w+) (?P<obj>.+?) in the (?P<loc>.*?)(?P=obj) hole", "{color} {obj}",
             "{loc}{obj} hole"),
    Template("packing-shapes", "pack the {obj} in the brown box",
             r"pack the (?P<obj>.+?) in the (?P<box>brown) box", "{obj}", "{box} box"),
    Template("separating-piles", "push the pile of {block_color} blocks into the {square_color} square",
             r"push the pile of (?P<block_color>.+?) blocks? into the (?P<square_color>.+?) square",
             "{block_color} block", "{square_color} square"),
    Template("align-rope", "align the rope from {direction}",
             r"align the rope from (?P<direction>.+)", "rope", "{direction}"),
    Template("pick-object-part-in-box", "pick the {colour} mug by its handle and place it in the brown box",
             r"pick the (?P<colour>.+?) mug by its handle and place it in the (?P<box>brown) box",
             "{colour} mug", "{box} box"),
    Template("spatial-mug-in-box", "pick the {colour} mug by its handle and place it in the brown box",
             r"pick the (?P<colour>.+?) mug by its handle and place it in the (?P<box>brown) box",
             "{colour} mug", "{box} box"),
    Template("novel-object-in-box", "pick the {obj} and place it into the brown box",
             r"pick the (?P<obj>.+?) and place it into the (?P<box>brown) box", "{obj}", "{box} box"),
)
"""Order matters where forms overlap: put-block-in-bowl is tried before stack-block-pyramid-seq. The
spatial study's mug task shares the mug task's form; a sentence parsed without a task name is read
as the earlier one, which gives the same phrases."""


def template_of(task: str) -> Template:
    """The template of a registered task family, e.g. 'put-block-in-bowl'."""
    for t in TEMPLATES:
        if t.task == task:
            return t
    raise KeyError(f"no instruction template for task {task!r}; known: {[t.task for t in TEMPLATES]}")
