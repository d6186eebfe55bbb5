"""The playground's callbacks, driven directly (no frontend): phrases move the relevancy maps to
the named object, the pick follows a rotated object, an action changes the scene and reports its
reward, and bad input becomes an error message in the app state instead of a traceback. The
equivariance demo's ``check_turn`` is tested on made-up turns (no training) and on a recorded one.

One few-shot GEM is trained for the module (2 demos, 40 steps); the module costs about 1.5 minutes on an idle 2-core machine.
Scene: put-block-in-bowl-seen-colors test seed 10001, "put the blue blocks in a brown bowl",
with red, green, orange, yellow and pink distractor blocks and a purple distractor bowl.
"""
import dataclasses
import json

import numpy as np
import pybullet as p
import pytest

from gem_lite.errors import InputError
from gem_lite.models import decode_action
from gem_lite.perception.geometry import quat_to_yaw
from gem_lite.sim.colors import COLORS
from gem_lite.viz.playground import Playground, PlaygroundApp, Turn, check_turn, train_small_agent

TASK, SEED = "put-block-in-bowl-seen-colors", 10001


@pytest.fixture(scope="module")
def playground(tmp_path_factory):
    agent = train_small_agent(tmp_path_factory.mktemp("playground"), n_demos=2, steps=40)
    pg = Playground(agent, TASK, SEED, "test")
    yield pg
    pg.close()


@pytest.fixture
def pg(playground):
    assert playground.set_task_seed(TASK, SEED, "test"), playground.error
    return playground


def bodies_of_color(pg, name: str) -> set[int]:
    """Task bodies whose URDF colour is the palette colour ``name``."""
    want = np.array(COLORS[name]) / 255
    return {b for b in pg.env.objects
            if np.abs(np.array(p.getVisualShapeData(b, physicsClientId=pg.env.client)[0][7][:3]) - want).max() < 1e-3}


def argmax_body(pg, m) -> int:
    u, v = np.unravel_index(np.argmax(m), m.shape)
    return int(pg.obs.top_down.segmentation[u, v])


def test_the_instruction_sets_the_phrases_and_the_maps_find_the_goal_objects(pg):
    assert (pg.pick_phrase, pg.place_phrase) == ("blue block", "brown bowl")
    rel = pg.decision.relevancy
    assert argmax_body(pg, rel.pick.fused) in pg.info["pick_bodies"]
    assert argmax_body(pg, rel.place.fused) in pg.info["place_bodies"]
    assert pg.relevancy_png.startswith(b"\x89PNG") and pg.actions_png.startswith(b"\x89PNG")
    assert "meshcat" in pg.scene_html.lower()


def test_changing_the_phrases_moves_the_fused_maps_to_the_newly_named_objects(pg):
    before_png, before_actions = pg.relevancy_png, pg.actions_png
    red, purple = bodies_of_color(pg, "red"), bodies_of_color(pg, "purple")
    assert red and purple and not red & set(pg.info["pick_bodies"])  # distractors, not the goal
    assert pg.set_phrases("red block", "purple bowl"), pg.error
    rel = pg.decision.relevancy
    assert (rel.pick.phrase, rel.place.phrase) == ("red block", "purple bowl")
    assert argmax_body(pg, rel.pick.fused) in red
    assert argmax_body(pg, rel.place.fused) in purple
    assert pg.relevancy_png != before_png and pg.actions_png != before_actions
    u, v, _ = decode_action(pg.decision.pick_map)  # the GEM pick follows the new phrase too
    assert int(pg.obs.top_down.segmentation[u, v]) in red


def test_rotating_the_object_rotates_it_in_pybullet_and_the_pick_stays_on_it(pg):
    body = pg.info["pick_bodies"][0]
    yaw0 = quat_to_yaw(p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)[1])
    maps = []
    for degrees in (0, 30, 60):
        assert pg.rotate_object(degrees), pg.error
        yaw = quat_to_yaw(p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)[1])
        assert abs(np.angle(np.exp(1j * (yaw - yaw0 - np.deg2rad(degrees))))) < 1e-4
        u, v, _ = decode_action(pg.decision.pick_map)
        assert pg.pick_object_cells()[u, v], f"pick argmax left the object at {degrees} deg"
        assert pg.angle_deg == degrees
        maps.append(pg.decision.pick_map)
    assert not np.allclose(maps[0], maps[1])  # the new observation changed the decision


def test_run_action_changes_the_scene_and_reports_the_reward(pg):
    body = pg.info["pick_bodies"][0]
    before = np.array(p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)[0])
    still = pg.scene_html
    assert pg.run_action(), pg.error
    after = np.array(p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)[0])
    s = pg.last_step
    assert s.reward > 0 and s.total_reward == pytest.approx(s.reward) and s.failure is None
    assert np.linalg.norm(after[:2] - before[:2]) > 0.05  # the block was carried to a bowl
    assert f"reward {s.reward:.2f}" in pg.status
    assert pg.scene_html != still and len(pg.scene_html) > len(still)  # the motion, not the still
    assert pg.info["step"] == 1


def test_bad_input_is_a_message_in_the_app_state_not_a_traceback(pg):
    png = pg.relevancy_png
    for pick, place in (("", "brown bowl"), ("blue block", "   ")):
        assert not pg.set_phrases(pick, place)
        assert "phrase is empty" in pg.error
        assert pg.relevancy_png == png and pg.pick_phrase == "blue block"  # the old maps stay
    assert not pg.set_instruction("make me a sandwich") and "cannot parse" in pg.error
    assert not pg.set_task_seed("no-such-task", 1) and "unknown task" in pg.error
    assert pg.task == TASK
    assert pg.set_phrases("blue block", "brown bowl") and pg.error is None  # recovers
    assert pg.run_action()
    assert not pg.rotate_object(30) and "choose a task and seed again" in pg.error


def test_the_widget_shell_forwards_edits_to_the_callbacks(pg):
    app = PlaygroundApp(pg, tasks=[TASK])
    before = app.relevancy.value
    app.pick.value = "red block"  # what typing + Enter does
    assert pg.pick_phrase == "red block" and app.relevancy.value != before
    app.place.value = ""
    assert "phrase is empty" in app.status.value and pg.place_phrase == "brown bowl"
    app.instruction.value = "put the yellow blocks in a purple bowl"
    assert (pg.pick_phrase, pg.place_phrase) == ("yellow block", "purple bowl")
    assert (app.pick.value, app.place.value) == ("yellow block", "purple bowl")


def _yaw(pg, body) -> float:
    return quat_to_yaw(p.getBasePositionAndOrientation(body, physicsClientId=pg.env.client)[1])


def test_turn_object_turns_the_object_the_pick_phrase_names(pg):
    red, goal = bodies_of_color(pg, "red"), pg.info["pick_bodies"][0]
    assert pg.set_phrases("red block", "purple bowl"), pg.error
    yaws = {b: _yaw(pg, b) for b in (*red, goal)}
    assert pg.rotate_object(90), pg.error
    assert pg.turned in red
    assert abs(np.angle(np.exp(1j * (_yaw(pg, pg.turned) - yaws[pg.turned] - np.pi / 2)))) < 1e-4
    assert _yaw(pg, goal) == pytest.approx(yaws[goal], abs=1e-9)  # the scene's own goal block stays
    assert "'red block' turned 90 deg" in pg.status
    assert pg.set_phrases("blue block", "brown bowl") and pg.rotate_object(45), pg.error
    assert pg.turned == goal and _yaw(pg, next(iter(red))) == pytest.approx(yaws[next(iter(red))], abs=1e-6)


def _act(pg, pick_body, place_xy):
    """Run the playground's action with the decision's action replaced by a given pick and place."""
    import dataclasses

    from gem_lite.perception.action import Action, Pose

    pos = p.getBasePositionAndOrientation(pick_body, physicsClientId=pg.env.client)[0]
    action = Action(pick=Pose((pos[0], pos[1], pos[2] + 0.02), 0.0), place=Pose((*place_xy, 0.06), 0.0))
    pg.decision = dataclasses.replace(pg.decision, action=action)
    assert pg.run_action(), pg.error


def test_the_status_reports_what_was_typed_apart_from_the_task_reward(pg):
    red = sorted(bodies_of_color(pg, "red"))
    purple = sorted(bodies_of_color(pg, "purple"))
    assert pg.set_phrases("red block", "purple bowl"), pg.error
    bowl_xy = p.getBasePositionAndOrientation(purple[0], physicsClientId=pg.env.client)[0][:2]
    _act(pg, red[0], bowl_xy)
    assert pg.outcome.moved == (red[0],) and pg.outcome.placed == (red[0],), pg.status
    assert "ended on the 'purple bowl'" in pg.status
    assert "scene's own task" in pg.status and "step reward 0.00" in pg.status  # blue blocks, brown bowl


def test_the_typed_outcome_fails_when_the_object_lands_elsewhere(pg):
    """Control: the same red block carried to an empty spot of the table is not 'on the purple bowl'."""
    red = sorted(bodies_of_color(pg, "red"))
    assert pg.set_phrases("red block", "purple bowl"), pg.error
    pos = p.getBasePositionAndOrientation(red[0], physicsClientId=pg.env.client)[0]
    _act(pg, red[0], (pos[0], pos[1] + (0.1 if pos[1] < 0 else -0.1)))
    assert pg.outcome.moved == (red[0],) and pg.outcome.placed == (), pg.status
    assert "not on a 'purple bowl'" in pg.status


def test_a_phrase_that_names_nothing_in_the_scene_gets_one_notice(pg):
    assert pg.set_phrases("white block", "cyan bowl"), pg.error
    notices = [n for n in pg.notes if n.startswith("nothing in this scene")]
    assert len(notices) == 2 and "'white block'" in notices[0] and "'cyan bowl'" in notices[1]
    assert len(pg.notes) == len(set(pg.notes))
    assert pg.set_phrases("blue block", "brown bowl") and not any(n.startswith("nothing") for n in pg.notes)
    assert pg.set_phrases("white block", "brown bowl")
    assert not pg.rotate_object(30) and "no movable object in this scene is a 'white block'" in pg.error


# ---- the equivariance demo's check (notebook 07): rotated, on the object, angle followed mod symmetry ----
MUG, BLOCK = 2 * np.pi, np.pi / 2  # shape symmetries (Goal.pick_symmetries): none, four-fold


def _turn(degrees, object_yaw_deg, pick_yaw_deg, on_object=True, symmetry=MUG, body=7):
    return Turn(float(degrees), body, np.deg2rad(object_yaw_deg), (10, 10), (12, 11), np.deg2rad(pick_yaw_deg),
                on_object, symmetry, 16, np.zeros((4, 4, 3), np.uint8))


def test_check_turn_passes_a_pick_that_turns_with_the_object():
    before = _turn(0, 30, 22.5)
    c = check_turn(before, _turn(90, 120, 112.5))
    assert c.rotated and c.on_object and c.followed and c.angle_error == pytest.approx(0, abs=1e-9)
    # the yaw wraps: 30 + 270 = 300 = -60 deg in pybullet, pick 22.5 + 270 = 292.5 deg
    assert check_turn(before, _turn(270, -60, 292.5)).followed
    assert check_turn(before, _turn(90, 120, 135)).followed  # one bin (22.5 deg) off: binning of two picks


def test_check_turn_fails_a_pick_that_does_not_follow_a_mug():
    """Mutation controls: each way of not following must fail the check."""
    before = _turn(0, 30, 22.5)
    stays = check_turn(before, _turn(90, 120, 22.5))  # the pick angle ignores the turn
    assert stays.rotated and not stays.followed and np.rad2deg(stays.angle_error) == pytest.approx(-90)
    assert not check_turn(before, _turn(90, 120, 157.5)).followed  # two bins off
    assert not check_turn(before, _turn(180, 210, 22.5)).followed  # a mug turned 180 deg is another mug
    assert not check_turn(before, _turn(90, 120, 112.5, on_object=False)).followed
    unturned = check_turn(before, _turn(90, 30, 112.5))  # commanded 90 deg, pybullet says it did not turn
    assert not unturned.rotated and not unturned.followed
    with pytest.raises(InputError, match="different objects"):
        check_turn(before, _turn(90, 120, 112.5, body=8))


def test_check_turn_counts_the_angle_modulo_the_objects_symmetry():
    """The pick that failed on the mug follows a square block: turned 90 deg, it is the same block."""
    before = _turn(0, 30, 22.5, symmetry=BLOCK)
    assert check_turn(before, _turn(90, 120, 22.5, symmetry=BLOCK)).followed
    assert check_turn(before, _turn(90, 120, 202.5, symmetry=BLOCK)).followed
    assert not check_turn(before, _turn(90, 120, 67.5, symmetry=BLOCK)).followed  # 45 deg off, mod 90


def test_record_turn_reads_the_turned_object_back_from_pybullet(pg):
    before, after = pg.record_turn(0), pg.record_turn(90)
    assert before.body == after.body == pg.turned == pg.info["pick_bodies"][0]
    assert after.object_yaw == pytest.approx(_yaw(pg, pg.turned)) and after.symmetry == pytest.approx(BLOCK)
    u, v, _ = decode_action(pg.decision.pick_map)
    assert after.pick_uv == (u, v) and after.on_object == bool(pg.pick_object_cells()[u, v])
    check = check_turn(before, after)
    assert check.rotated and check.on_object == after.on_object
    # control: a record whose object did not turn in the simulator is caught
    assert not check_turn(before, dataclasses.replace(after, object_yaw=before.object_yaw)).rotated
    red = bodies_of_color(pg, "red")
    assert pg.pick_symmetry(next(iter(red))) == pytest.approx(MUG)  # a distractor: no symmetry assumed
    assert pg.set_phrases("white block", "brown bowl"), pg.error
    with pytest.raises(InputError, match="no movable object"):
        pg.record_turn(30)


# ---- what an edit sends to the browser ---------------------------------------------------------------
def record_sent(app, monkeypatch) -> dict:
    """{widget attribute of ``app``: bytes of state sent to the frontend}, filled as edits happen
    (every ipywidgets state update goes through ``Widget._send``)."""
    from ipywidgets import Widget

    names, sent, send = {id(w): k for k, w in vars(app).items() if isinstance(w, Widget)}, {}, Widget._send

    def counting(widget, msg, buffers=None):
        name = names.get(id(widget), type(widget).__name__)
        size = len(json.dumps(msg.get("state", {}))) + sum(len(b) for b in buffers or [])
        sent[name] = sent.get(name, 0) + size
        return send(widget, msg, buffers)

    monkeypatch.setattr(Widget, "_send", counting)
    return sent


def test_a_phrase_edit_sends_the_maps_and_status_not_the_meshcat_page(pg, monkeypatch):
    app = PlaygroundApp(pg, tasks=[TASK])
    page = len(app.scene.value)
    assert page > 500_000  # meshcat's viewer bundle is inside every page
    sent = record_sent(app, monkeypatch)
    for edit in (lambda: setattr(app.pick, "value", "red block"),
                 lambda: setattr(app.instruction, "value", "put the green cube in the purple bowl")):
        sent.clear()
        edit()
        assert {"relevancy", "actions", "status"} <= set(sent) and "scene" not in sent, sent
        assert sum(sent.values()) < page / 2
    sent.clear()  # control: a turn changes the scene, and then the counter does see the page go
    app.angle.value = 30.0
    assert sent.get("scene", 0) > page, sent


def test_the_page_count_catches_a_playground_that_rebuilds_the_page_per_phrase(pg, monkeypatch):
    """Mutation control: a playground whose page changes on every phrase edit (e.g. a title naming
    the phrases) re-sends it, and the same count must report that."""
    app = PlaygroundApp(pg, tasks=[TASK])
    recompute = Playground._recompute

    def rebuilding(self, scene=False):
        recompute(self, scene=True)
        self.scene_html += f"<!-- {self.pick_phrase} -->"

    monkeypatch.setattr(Playground, "_recompute", rebuilding)
    sent = record_sent(app, monkeypatch)
    app.pick.value = "red block"
    assert sent.get("scene", 0) > len(pg.scene_html), sent
