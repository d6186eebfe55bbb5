"""The task registry: CLI name -> task class. A new task is one small module plus one line here.

TASKS are the benchmark's (the paper's tables are built from them, ``experiments.cells``);
STUDY_TASKS are the testbeds of the generalisation studies (paper Sec. IV-C,
``experiments.studies``), kept apart so that no table grows with them. ``make_task`` and
``task_names`` know both.
"""
from __future__ import annotations

from ...errors import InputError
from .align_rope import AlignRope
from .novel_object_in_box import NovelObjectInBox
from .assembling_kits_seq import AssemblingKitsSeq
from .packing_boxes_pairs import PackingBoxesPairs
from .packing_shapes import PackingShapes
from .pick_object_part_in_box import PickObjectPartInBox
from .put_block_in_bowl import PutBlockInBowl
from .separating_piles import SeparatingPiles
from .spatial_mug_in_box import SpatialMugInBox
from .stack_block_pyramid_seq import StackBlockPyramidSeq
from .task import Goal, Part, Target, Task, Zone, box_points
from .towers_of_hanoi_seq import TowersOfHanoiSeq

TASKS: dict[str, type[Task]] = {
    PutBlockInBowl.name: PutBlockInBowl,
    StackBlockPyramidSeq.name: StackBlockPyramidSeq,
    TowersOfHanoiSeq.name: TowersOfHanoiSeq,
    PackingBoxesPairs.name: PackingBoxesPairs,
    AssemblingKitsSeq.name: AssemblingKitsSeq,
    PackingShapes.name: PackingShapes,
    SeparatingPiles.name: SeparatingPiles,
    AlignRope.name: AlignRope,
    PickObjectPartInBox.name: PickObjectPartInBox,
}
STUDY_TASKS: dict[str, type[Task]] = {
    SpatialMugInBox.name: SpatialMugInBox,
    NovelObjectInBox.name: NovelObjectInBox,
}
ALL_TASKS: dict[str, type[Task]] = {**TASKS, **STUDY_TASKS}


def task_names() -> list[str]:
    """Every registered task with its variants, e.g. 'put-block-in-bowl-seen-colors' (the studies'
    parametrised variants by their listed examples)."""
    return [f"{name}-{v}" if v else name for name, cls in ALL_TASKS.items() for v in (cls.variants or (None,))]


def make_task(full_name: str) -> Task:
    """'put-block-in-bowl-unseen-colors' -> a fresh task instance; unknown names list the valid ones."""
    for name, cls in ALL_TASKS.items():
        if full_name == name and not cls.variants:
            return cls()
        if full_name.startswith(name + "-") and cls.variants:
            variant = full_name[len(name) + 1:]
            if cls.has_variant(variant):
                return cls(variant=variant)
            raise InputError(f"unknown variant {variant!r} of task {name!r}; valid variants: "
                             f"{', '.join(cls.variants)}{cls.variant_rule}")
    raise InputError(f"unknown task {full_name!r}; valid tasks: {', '.join(task_names())}")


__all__ = ["ALL_TASKS", "STUDY_TASKS", "TASKS", "Goal", "Part", "Target", "Task", "Zone", "box_points", "make_task",
           "task_names"]
