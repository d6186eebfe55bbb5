"""Every body a task names carries a label in the task's own words, and the instruction's phrases
name exactly the bodies the goal uses: the ground truth of what a typed phrase refers to."""
import pytest

from gem_lite.relevancy.language import parse_instruction
from gem_lite.relevancy.sentences import names
from gem_lite.sim.tasks import TASKS

VARIANTS = [name + ("-seen-colors" if cls.variants else "") for name, cls in TASKS.items() if name != "align-rope"]


def named(env, phrase: str) -> set[int]:
    return {body for body, label in env.labels.items() if names(phrase, label)}


@pytest.mark.parametrize("task", VARIANTS)
def test_the_instruction_names_the_goal_bodies(env, task):
    env.reset(task, 10001, "test")
    goal = env.task.goals[0]
    goals = parse_instruction(goal.instruction, task)
    assert set(goal.objects) <= named(env, goals.pick), (goals.pick, env.labels)
    assert set(goal.target_bodies) <= named(env, goals.place), (goals.place, env.labels)


def test_put_block_in_bowl_phrases_name_nothing_else(env):
    """Control: distractors have other colours, so the phrases name exactly the goal's bodies."""
    env.reset("put-block-in-bowl-seen-colors", 10001, "test")
    goal = env.task.goals[0]
    goals = parse_instruction(goal.instruction)
    assert named(env, goals.pick) == set(goal.objects)
    assert named(env, goals.place) == set(goal.target_bodies)
    assert not named(env, "purple elephant")


@pytest.mark.parametrize("phrase,label,expected", [
    ("red block", "red block", True), ("block", "red block", True), ("red block", "blue block", False),
    ("red and blue block", "blue block", True), ("red and blue block", "green block", False),
    ("red cube", "red block", True), ("letter r shape hole", "left letter R shape hole", True),
    ("middle of the stand", "middle of the stand", True), ("red bowl", "red block", False)])
def test_names(phrase, label, expected):
    assert names(phrase, label) is expected
