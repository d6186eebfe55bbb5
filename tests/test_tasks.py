"""Every registered task and variant: the oracle solves its test seeds, the same seed gives the same
scene, a replay draws every visual shape, and bad names are refused with the valid ones.

The oracle check runs ``--oracle-seeds`` test seeds per variant (2 by default, to keep CI short; the
issue's check is ``pytest tests/test_tasks.py -k oracle --oracle-seeds 20``).
"""
import warnings

import pytest
from helpers import drawn_shapes, visual_shapes

from gem_lite.sim import TASKS, evaluate, make_task, task_names
from gem_lite.sim.oracle import oracle_action
from gem_lite.viz.replay import replay_html

APPROXIMATE = ("separating-piles", "align-rope")
"""Tasks whose benchmark oracle is approximate too (pushes, rope): goal >= 90 instead of >= 99."""
ONE_PER_TASK = [name + ("-seen-colors" if cls.variants else "") for name, cls in TASKS.items()]


@pytest.mark.parametrize("task", task_names())
def test_oracle_solves_the_test_seeds(env, task, oracle_seeds):
    result = evaluate(None, task, "test", oracle_seeds, env=env, progress=False)
    assert result.seeds[0] == 10001 and len(result.seeds) == oracle_seeds
    goal = 90 if task.startswith(APPROXIMATE) else 99
    assert result.score >= goal, [(r["seed"], round(r["total_reward"], 2), r["failures"]) for r in result.records]


@pytest.mark.parametrize("task", task_names())
def test_same_seed_same_scene_and_instructions(env, task):
    def scene(seed):
        _, info = env.reset(task, seed, "test")
        return info["objects"], [g.instruction for g in env.task.goals]
    first = scene(10003)
    assert scene(10003) == first
    assert scene(10005)[0] != first[0]


@pytest.mark.parametrize("task", ONE_PER_TASK)
def test_replay_draws_every_visual_shape(env, task):
    env.reset(task, 10003, "test")
    action = oracle_action(env)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*cannot be drawn")  # a skipped shape warns
        page, rewards = replay_html(task, 10003, "test", [action], env=env)
    drawn, meshes = drawn_shapes(page)
    assert drawn == visual_shapes(env) and len(rewards) == 1
    for mesh in meshes.values():  # kitting shapes come from their own outline meshes
        assert mesh.count("\nv ") > 20 and "\nf " in mesh


@pytest.mark.parametrize("name", [n for n, cls in TASKS.items() if cls.variants])
def test_unknown_variant_lists_the_valid_ones(name):
    valid = ", ".join(TASKS[name].variants)
    with pytest.raises(ValueError, match=f"valid variants: {valid}"):
        make_task(f"{name}-fancy-colors")

