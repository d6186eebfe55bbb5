"""The instruction playground (notebook 07): edit the phrases, see relevancy and action maps follow.

``Playground`` is a plain class holding the state (scene, phrases, maps, last result) whose
callbacks produce PNG bytes and HTML strings; ``PlaygroundApp`` is a thin ipywidgets shell that
only forwards widget events to those callbacks and copies the results into ``Image`` / ``HTML``
widgets. Tests drive the callbacks directly (no frontend needed).

    pg = Playground(agent, "put-block-in-bowl-seen-colors", seed=10001, split="test")
    pg.set_phrases("green block", "red bowl")   # recompute R^pick, R^place and both action maps
    pg.rotate_object(45)                        # turn the object the pick phrase names 45 deg about z
    pg.run_action()                             # execute the argmax action in pybullet
    pg.relevancy_png, pg.actions_png, pg.scene_html, pg.error, pg.status, pg.outcome

    turns = [pg.record_turn(d) for d in (0, 90, 180)]   # the equivariance demo (notebook 07)
    check_turn(turns[0], turns[1])                      # rotated? pick on it? angle followed mod symmetry?

What the phrases name is read from the scene's labels (``Environment.register``): the object the
pick phrase names is the one "turn object" turns, a phrase that names nothing in the scene gets a
notice, and after an action ``outcome`` says whether an object the pick phrase names ended on a
body the place phrase names, apart from the scene's own task reward.

Bad input (an empty phrase, an unknown task, an over episode) never raises out of a callback: the
message lands in ``pg.error`` and the previous maps stay on screen.

The equivariance demo: ``record_turn`` turns the object and stores what the simulator and GEM then
say (a ``Turn``); ``check_turn`` compares two of them: the object's yaw in pybullet changed by the
commanded angle, the pick argmax is on the object, and the pick yaw changed by the object's yaw
change modulo the object's shape symmetry (``Goal.pick_symmetries``: a mug has none, 360 deg; a
block 90 deg), within one rotation bin. The oracle picks with the tool yaw aligned to the object
modulo that symmetry (``sim.oracle.grasp_yaw``), so that is what a trained pick map learned.
"""
from __future__ import annotations

import html as html_lib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from ..errors import GemLiteError, InputError, StateError
from ..models import decode_action
from ..perception.geometry import quat_to_yaw, yaw_to_quat
from ..relevancy.language import parse_instruction
from ..relevancy.sentences import names
from ..sim.env import Environment
from ..sim.oracle import grasp_yaw
from ..sim.rollout import seed_everything
from ..sim.tasks import make_task
from ..training.agent import Agent, load_agent
from .recorder import MeshcatRecorder
from .figures.training import action_maps_figure, relevancy_figure, to_png


PNG_DPI = 110
"""Resolution of the app's map PNGs: an 8-inch figure is 880 px, wider than its half of a notebook
row, so the browser scales it down (sharp) instead of up (blurred, as the former 80 dpi was)."""


@dataclass(frozen=True)
class TypedOutcome:
    """Did the last action do what was typed? moved: bodies the pick phrase names that moved more
    than 1 cm; placed: those of them that ended on a body the place phrase names."""

    pick: str
    place: str
    moved: tuple[int, ...]
    placed: tuple[int, ...]

    def __str__(self) -> str:
        if not self.moved:
            return f"typed: no '{self.pick}' moved"
        where = f"on the '{self.place}'" if self.placed else f"not on a '{self.place}'"
        return f"typed: {len(self.moved)} '{self.pick}' moved, {len(self.placed) or 'none'} ended {where}"


@dataclass(frozen=True)
class Turn:
    """The turned object and GEM's pick after one ``Playground.record_turn``.

    degrees: the commanded turn from the reset pose. body: the turned object. object_yaw: its yaw
    about world z, rad, read back from pybullet. object_uv: the top-down cell (row u, column v)
    under its origin. pick_uv, pick_yaw: the pick argmax cell and its bin's tool yaw (rad).
    on_object: the argmax cell shows the object (top-down segmentation). symmetry: the object's
    shape symmetry, rad (``Playground.pick_symmetry``). n_bins: rotation bins of the pick map.
    colormap: (H, W, 3) uint8 top-down image after the turn (rows along world y).
    """

    degrees: float
    body: int
    object_yaw: float
    object_uv: tuple[int, int]
    pick_uv: tuple[int, int]
    pick_yaw: float
    on_object: bool
    symmetry: float
    n_bins: int
    colormap: np.ndarray


@dataclass(frozen=True)
class TurnCheck:
    """``check_turn`` of a turn against a reference turn of the same object. rotated: the object's yaw in pybullet
    changed by the commanded angle. angle_error: rad, the pick yaw's change minus the object yaw's,
    reduced modulo the object's symmetry into [-s/2, s/2) (0 for a round object). followed: rotated,
    the pick on the object and |angle_error| at most one rotation bin."""

    rotated: bool
    on_object: bool
    angle_error: float
    followed: bool


YAW_TOLERANCE = 1e-3
"""rad: how close pybullet's yaw must come to the commanded one (it stores float quaternions)."""


def check_turn(before: Turn, after: Turn) -> TurnCheck:
    """Did the object turn, and did GEM's pick follow it? (see ``TurnCheck``; module docstring).

    The pick yaws are bin yaws, each within half a bin of what it stands for, so a pick that follows
    exactly may still differ by up to one bin: that is the tolerance.
    """
    if before.body != after.body:
        raise InputError(f"the two turns turned different objects ({before.body} and {after.body}): "
                         f"compare turns of one object")
    turned = after.object_yaw - before.object_yaw
    # grasp_yaw(a, s): the angle a reduced modulo s into [-s/2, s/2) (0 for s = 0, a round object)
    rotated = abs(grasp_yaw(turned - np.deg2rad(after.degrees - before.degrees), 2 * np.pi)) < YAW_TOLERANCE
    error = grasp_yaw(after.pick_yaw - before.pick_yaw - turned, after.symmetry)
    followed = rotated and after.on_object and abs(error) <= 2 * np.pi / after.n_bins + 1e-9
    return TurnCheck(rotated, after.on_object, float(error), followed)


@dataclass
class StepResult:
    """What the last ``run_action`` did: reward of the step, episode total, failure reason, done."""

    reward: float
    total_reward: float
    failure: str | None
    done: bool


class Playground:
    """State + callbacks of the playground app (see the module docstring).

    agent: a trained ``Agent`` (``load_agent(ckpt)`` or ``train_small_agent``). env: an
    ``Environment`` to reuse (one is created and owned otherwise; ``close()`` releases it).
    """

    def __init__(self, agent: Agent, task: str = "put-block-in-bowl-seen-colors", seed: int = 10001,
                 split: str = "test", env: Environment | None = None):
        self.agent = agent
        self._own_env = env is None
        self.env = env or Environment()
        self.task, self.seed, self.split = task, seed, split
        self.pick_phrase = self.place_phrase = ""
        self.obs = self.info = self.decision = None
        self.error: str | None = None
        self.notes: list[str] = []  # warnings of the last callback (e.g. words the CLIP model does not know)
        self.angle_deg = 0.0
        self.last_step: StepResult | None = None
        self.relevancy_png = self.actions_png = b""
        self.scene_html = ""
        self._rest: dict[int, tuple] = {}  # body -> (position, yaw) at reset, for turning objects
        self.turned: int | None = None  # the body "turn object" last turned
        self.outcome: TypedOutcome | None = None  # of the last action, for the typed phrases
        if not self.set_task_seed(task, seed, split):
            raise InputError(self.error)

    # ----- callbacks -------------------------------------------------------------------------
    def set_task_seed(self, task: str, seed: int, split: str | None = None) -> bool:
        """New scene; the phrases become those of its instruction. Returns False on bad input."""
        def reset():
            split_ = split or self.split
            make_task(task)
            self.agent.check_task(task)
            before = self.env.task
            try:  # env.reset checks split and seed before it changes anything
                seed_everything(int(seed))
                obs, info = self.env.reset(task, seed, split_)
            except Exception:
                if self.obs is not None and self.env.task is not before:  # half-built: the previous scene, anew
                    self.obs, self.info = self.env.reset(self.task, self.seed, self.split)
                    self._scene_reset()
                raise
            self.task, self.seed, self.split = task, int(seed), split_
            self.obs, self.info = obs, info
            self._scene_reset()
            goals = parse_instruction(info["instruction"], task)
            self.pick_phrase, self.place_phrase = goals.pick, goals.place
            self._recompute(scene=True)
        return self._guard(reset)

    def set_phrases(self, pick: str, place: str) -> bool:
        """Ask about other objects: recompute the maps for these phrases. False on bad input."""
        def apply():
            for role, phrase in (("pick", pick), ("place", place)):
                if not isinstance(phrase, str) or not phrase.strip():
                    raise InputError(f"the {role} phrase is empty: name an object, e.g. "
                                     f"'{'red block' if role == 'pick' else 'blue bowl'}'")
            self.pick_phrase, self.place_phrase = " ".join(pick.split()), " ".join(place.split())
            self._recompute()
        return self._guard(apply)

    def set_instruction(self, instruction: str) -> bool:
        """Parse a whole instruction into the two phrases, then ``set_phrases``: the task's template
        or a free-form sentence ("place every red cube inside the green bowl", ``relevancy/sentences.py``)."""
        goals = []
        if not self._guard(lambda: goals.append(parse_instruction(instruction, self.task, fallback="free-form"))):
            return False
        return self.set_phrases(goals[0].pick, goals[0].place)

    def rotate_object(self, degrees: float) -> bool:
        """Turn the picked object to ``degrees`` about world z relative to its pose at reset (in
        place, no physics step), re-render the cameras and recompute maps and action."""
        def apply():
            if not np.isfinite(float(degrees)):
                raise InputError(f"the angle must be a finite number of degrees, got {degrees!r}")
            if self.last_step is not None:
                raise StateError("the scene has changed since the reset (an action ran); "
                                 "choose a task and seed again to rotate the object")
            body = self.selected_object()
            if self.turned is not None and self.turned != body:  # one object turned at a time
                self._pose(self.turned, 0.0)
            self._pose(body, float(degrees))
            self.turned, self.angle_deg = body, float(degrees)
            self.obs, self.info = self.env.render(), self.env.info()
            self._recompute(scene=True)
        return self._guard(apply)

    def run_action(self) -> bool:
        """Execute the current argmax action; the replay of the motion becomes ``scene_html``."""
        def apply():
            if self.env.done:
                raise StateError("this episode is over; choose a task and seed to start a new one")
            before = {b: self._position(b) for b in self._named(self.pick_phrase)}
            recorder = MeshcatRecorder(self.env.client, fps=self.env.config.hz / self.env.config.frame_every)
            recorder.capture()
            self.env.frame_callbacks.append(recorder.capture)
            try:
                obs, reward, done, info = self.env.step(self.decision.action)
            finally:
                self.env.frame_callbacks.remove(recorder.capture)
            recorder.capture()
            self.scene_html = recorder.to_html(title=f"gem_lite playground: {self.task} seed {self.seed}")
            self.obs, self.info = obs, info
            self.last_step = StepResult(float(reward), float(info["total_reward"]), info["failure"], bool(done))
            self.outcome = self._typed_outcome(before)
            self._recompute()
        return self._guard(apply)

    # ----- derived ---------------------------------------------------------------------------
    @property
    def status(self) -> str:
        """One line for the app: the scene, the phrases, what the last step did for the typed phrases
        and, labelled apart, the scene's own task reward."""
        line = f"{self.task} seed {self.seed} ({self.split}): pick '{self.pick_phrase}', place '{self.place_phrase}'"
        if self.angle_deg:
            line += f", '{self.env.labels.get(self.turned, 'object')}' turned {self.angle_deg:.0f} deg"
        if self.last_step is not None:
            s = self.last_step
            line += f" | {self.outcome}" if self.outcome else ""
            line += (f" | scene's own task ('{self.info['instruction']}'): step reward {s.reward:.2f}, "
                     f"total {s.total_reward:.2f}")
            line += f", failed: {s.failure}" if s.failure else ""
            line += ", episode done" if s.done else ""
        return line

    def record_turn(self, degrees: float) -> Turn:
        """``rotate_object(degrees)`` (raising its error instead of storing it), then what pybullet
        and GEM's pick say about the turned object (a ``Turn``, for ``check_turn``)."""
        if not self.rotate_object(degrees):
            raise InputError(self.error)
        body, top = self.turned, self.obs.top_down
        u, v, _ = decode_action(self.decision.pick_map)
        x, y = self._position(body)[:2]
        return Turn(float(degrees), body, self._yaw(body), tuple(int(c) for c in top.grid.xy_to_pix(x, y)),
                    (u, v), float(self.decision.action.pick.yaw), bool(top.segmentation[u, v] == body),
                    self.pick_symmetry(body), int(self.decision.pick_map.shape[0]), top.colormap.copy())

    def pick_symmetry(self, body: int) -> float:
        """The shape symmetry (rad) of ``body`` from the scene's goals (``Goal.pick_symmetries``);
        2 pi (none assumed, the strictest check) for a body that no goal names."""
        for goal in self.env.task.goals:
            if body in goal.objects:
                return goal.pick_symmetry(goal.objects.index(body))
        return 2 * np.pi

    def pick_object_cells(self) -> np.ndarray:
        """(H, W) bool: cells of the top-down map showing the object the pick phrase selects."""
        return self.obs.top_down.segmentation == self.selected_object()

    def selected_object(self) -> int:
        """The movable body the pick phrase names (the turned one while it still qualifies; of
        several, the one under the fused pick relevancy's argmax, else the first by id)."""
        named = [b for b in self._named(self.pick_phrase) if b in self._rest]
        if self.turned in named:
            return self.turned
        u, v = np.unravel_index(np.argmax(self.decision.relevancy.pick.fused), self.obs.top_down.segmentation.shape)
        under = int(self.obs.top_down.segmentation[u, v])
        if named:
            return under if under in named else named[0]
        raise InputError(f"no movable object in this scene is a '{self.pick_phrase}': name one of "
                         f"{sorted(set(self.env.labels[b] for b in self._rest if b in self.env.labels))}")

    def close(self) -> None:
        if self._own_env:
            self.env.close()

    # ----- internals -------------------------------------------------------------------------
    def _guard(self, fn) -> bool:
        """Run a callback; an exception becomes ``self.error`` (state left as it was where it failed)."""
        self.error = None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                fn()
            except GemLiteError as err:  # anything else is a bug: it raises
                self.error = f"{type(err).__name__}: {err}"
        self.notes = list(dict.fromkeys(str(w.message) for w in caught))  # each warning once
        return self.error is None

    def _scene_reset(self) -> None:
        """After an env reset: no step taken, nothing turned, every movable body's rest pose."""
        self.last_step, self.angle_deg, self.turned, self.outcome = None, 0.0, None, None
        self._rest = {b: (self._position(b), self._yaw(b)) for b in self.env.movable}

    def _named(self, phrase: str) -> list[int]:
        """Bodies of the scene the phrase names, by their labels (ids ascending)."""
        return sorted(b for b, label in self.env.labels.items() if names(phrase, label))

    def _position(self, body: int) -> np.ndarray:
        return np.array(p.getBasePositionAndOrientation(body, physicsClientId=self.env.client)[0])

    def _yaw(self, body: int) -> float:
        return quat_to_yaw(p.getBasePositionAndOrientation(body, physicsClientId=self.env.client)[1])

    def _pose(self, body: int, degrees: float) -> None:
        """Put ``body`` back at its reset position, turned ``degrees`` about world z from its reset yaw."""
        position, yaw = self._rest[body]
        p.resetBasePositionAndOrientation(body, position, yaw_to_quat(yaw + np.deg2rad(degrees)),
                                          physicsClientId=self.env.client)

    def _on(self, body: int, place: int) -> bool:
        """``body``'s origin is over ``place``: inside its axis-aligned footprint, or within the task's
        position tolerance of its origin (a hole or a tile may be smaller than what goes on it)."""
        xy = self._position(body)[:2]
        lo, hi = (np.array(c[:2]) for c in p.getAABB(place, physicsClientId=self.env.client))
        near = np.linalg.norm(xy - self._position(place)[:2]) <= type(self.env.task).pos_eps
        return bool(near or ((lo <= xy) & (xy <= hi)).all())

    def _typed_outcome(self, before: dict[int, np.ndarray]) -> TypedOutcome:
        places = self._named(self.place_phrase)
        moved = tuple(b for b, xyz in before.items() if np.linalg.norm(self._position(b) - xyz) > 0.01)
        placed = tuple(b for b in moved if any(self._on(b, q) for q in places if q != b))
        return TypedOutcome(self.pick_phrase, self.place_phrase, moved, placed)

    def _recompute(self, scene: bool = False) -> None:
        self.decision = self.agent.decide_phrases(self.obs, self.pick_phrase, self.place_phrase, show_relevancy=True)
        if self.env.labels:  # the scene says what its bodies are: tell when a phrase names none of them
            for role, phrase in (("pick", self.pick_phrase), ("place", self.place_phrase)):
                if not self._named(phrase):
                    warnings.warn(f"nothing in this scene is a '{phrase}' (the {role} phrase): the {role} map "
                                  f"can only show what looks most like it")
        colormap = self.obs.top_down.colormap
        self.relevancy_png = to_png(relevancy_figure(colormap, self.decision.relevancy,
                                                     f"relevancy maps, seed {self.seed}"), dpi=PNG_DPI)
        a = self.decision.action
        self.actions_png = to_png(action_maps_figure(
            colormap, {"GEM" if self.agent.policy.kind == "gem" else self.agent.policy.kind: self.decision},
            f"pick yaw {np.rad2deg(a.pick.yaw):.0f} deg, place yaw {np.rad2deg(a.place.yaw):.0f} deg"), dpi=PNG_DPI)
        if scene:  # a still of the current scene (one frame), replaced by the motion after run_action
            recorder = MeshcatRecorder(self.env.client)
            recorder.capture()
            self.scene_html = recorder.to_html(title=f"gem_lite playground: {self.task} seed {self.seed}")


def iframe(page: str, height: int = 360) -> str:
    """An HTML snippet showing a self-contained page (meshcat replay) in an ``srcdoc`` iframe."""
    return (f'<iframe srcdoc="{html_lib.escape(page, quote=True)}" '
            f'style="width: 100%; height: {int(height)}px; border: none"></iframe>')


def train_small_agent(out: str | Path, n_demos: int = 2, steps: int = 40, batch_size: int = 2,
                      task: str = "put-block-in-bowl-seen-colors", progress: bool = False) -> Agent:
    """A few-shot GEM for the playground when no checkpoint is given: collect ``n_demos`` oracle
    demos into ``out/data``, train into ``out/gem.ckpt`` (resumes / reuses it), load the agent.
    Measured: 2 demos, 40 steps at batch 2 put pick and place on the named objects on 4 of 4
    test seeds. The mug task (pick-object-part-in-box, notebook 07's turn demo) needs more for the
    pick angle: with 4 demos, 120 steps the pick followed 30 of 30 turns of the mug (90, 180, 270
    deg, ``check_turn``) on val seeds 1-19; with 4 demos, 80 steps 10 of 18 (val 1-11), with 2 / 40
    1 of 12 (val 1-7)."""
    from ..sim.rollout import collect
    from ..training.run import TrainSpec, train
    from ..training.trainer import TrainConfig

    out = Path(out)
    collect(task, "train", n_demos, out / "data", progress=progress)
    train(TrainSpec((task,), n_demos, n_val=0), out / "data", out / "gem.ckpt",
          TrainConfig(steps=steps, batch_size=batch_size, val_every=0, checkpoint_every=0), progress=progress)
    return load_agent(out / "gem.ckpt")


class PlaygroundApp:
    """The ipywidgets shell around a ``Playground``: every handler calls one callback, then ``refresh``.

    ``refresh`` assigns every widget, but a widget sends its state to the browser only when the
    value changed (traitlets compares), and the meshcat page is rebuilt only for a new scene: a
    phrase edit sends the two map images, the status line and the edited phrases, not the page.
    """

    def __init__(self, playground: Playground, tasks: list[str] | None = None):
        import ipywidgets as w

        from ..sim.tasks import task_names

        self.pg = pg = playground
        self.task = w.Dropdown(options=tasks or task_names(), value=pg.task, description="task")
        self.seed = w.BoundedIntText(value=pg.seed, min=0, max=10**6, description="seed")
        self.split = w.Dropdown(options=["train", "val", "test"], value=pg.split, description="split")
        self.new_scene = w.Button(description="new scene")
        self.instruction = w.Text(description="instruction", continuous_update=False,
                                  placeholder="put the red blocks in a blue bowl",
                                  layout=w.Layout(width="60%"))
        self.pick = w.Text(value=pg.pick_phrase, description="pick", continuous_update=False)
        self.place = w.Text(value=pg.place_phrase, description="place", continuous_update=False)
        self.angle = w.FloatSlider(value=0.0, min=-180, max=180, step=15, description="turn object",
                                   continuous_update=False)
        self.run = w.Button(description="run action", button_style="primary")
        self.status = w.HTML()
        # half the row each, never wider than the PNG: the browser only scales the images down (sharp)
        half = w.Layout(width="49%", max_width="fit-content", height="auto", object_fit="contain")
        self.relevancy = w.Image(format="png", layout=half)
        self.actions = w.Image(format="png", layout=half)
        self.scene = w.HTML()

        self.new_scene.on_click(lambda _: self.on_new_scene())
        self.instruction.observe(lambda ch: self.on_instruction(ch["new"]), names="value")
        self.pick.observe(lambda _: self.on_phrases(), names="value")
        self.place.observe(lambda _: self.on_phrases(), names="value")
        self.angle.observe(lambda ch: self.on_angle(ch["new"]), names="value")
        self.run.on_click(lambda _: self.on_run())
        self.widget = w.VBox([
            w.HBox([self.task, self.seed, self.split, self.new_scene]),
            self.instruction, w.HBox([self.pick, self.place]), w.HBox([self.angle, self.run]), self.status,
            w.HBox([self.relevancy, self.actions]), self.scene])
        self._syncing = False
        self._page: str | None = None  # the scene page in the iframe, for ``refresh``
        self.refresh()

    # handlers: one callback each
    def on_new_scene(self):
        self.pg.set_task_seed(self.task.value, self.seed.value, self.split.value)
        self.refresh()

    def on_instruction(self, text: str):
        self.pg.set_instruction(text)
        self.refresh()

    def on_phrases(self):
        if not self._syncing:
            self.pg.set_phrases(self.pick.value, self.place.value)
            self.refresh()

    def on_angle(self, degrees: float):
        if not self._syncing:
            self.pg.rotate_object(degrees)
            self.refresh()

    def on_run(self):
        self.pg.run_action()
        self.refresh()

    def refresh(self):
        """Copy the playground's state into the widgets (without re-firing the handlers)."""
        pg, self._syncing = self.pg, True
        try:
            self.pick.value, self.place.value, self.angle.value = pg.pick_phrase, pg.place_phrase, pg.angle_deg
        finally:
            self._syncing = False
        self.relevancy.value, self.actions.value = pg.relevancy_png, pg.actions_png
        if pg.scene_html != self._page:  # the page (~1 MB: meshcat's viewer is inside) only when it changed
            self.scene.value, self._page = iframe(pg.scene_html), pg.scene_html
        text = html_lib.escape(pg.status)
        if pg.error:
            text += f'<br><b style="color: #c62828">{html_lib.escape(pg.error)}</b>'
        for note in pg.notes:
            text += f'<br><i style="color: #8d6e00">{html_lib.escape(note)}</i>'
        self.status.value = text


__all__ = ["Playground", "PlaygroundApp", "StepResult", "Turn", "TurnCheck", "TypedOutcome", "check_turn", "iframe",
           "train_small_agent"]
