"""The instruction playground (notebook 07): edit the phrases, see relevancy and action maps follow.

``Playground`` is a plain class holding the state (scene, phrases, maps, last result) whose
callbacks produce PNG bytes and HTML strings; ``PlaygroundApp`` is a thin ipywidgets shell that
only forwards widget events to those callbacks and copies the results into ``Image`` / ``HTML``
widgets. Tests drive the callbacks directly (no frontend needed).

    pg = Playground(agent, "put-block-in-bowl-seen-colors", seed=10001, split="test")
    pg.set_phrases("green block", "red bowl")   # recompute R^pick, R^place and both action maps
    pg.rotate_object(45)                        # turn the picked object 45 deg about world z
    pg.run_action()                             # execute the argmax action in pybullet
    pg.relevancy_png, pg.actions_png, pg.scene_html, pg.error, pg.status

Bad input (an empty phrase, an unknown task, an over episode) never raises out of a callback: the
message lands in ``pg.error`` and the previous maps stay on screen.
"""
from __future__ import annotations

import html as html_lib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from ..perception.geometry import quat_to_yaw, yaw_to_quat
from ..relevancy.language import parse_instruction
from ..sim.env import Environment
from ..sim.rollout import seed_everything
from ..sim.tasks import make_task
from ..training.agent import Agent, load_agent
from .recorder import MeshcatRecorder
from .figures.training import action_maps_figure, relevancy_figure, to_png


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
        self._base_pose = None  # (body, position, yaw) of the picked object at reset
        if not self.set_task_seed(task, seed, split):
            raise ValueError(self.error)

    # ----- callbacks -------------------------------------------------------------------------
    def set_task_seed(self, task: str, seed: int, split: str | None = None) -> bool:
        """New scene; the phrases become those of its instruction. Returns False on bad input."""
        def reset():
            split_ = split or self.split
            make_task(task)
            self.agent.check_task(task)
            seed_everything(int(seed))
            obs, info = self.env.reset(task, int(seed), split_)
            self.task, self.seed, self.split = task, int(seed), split_
            self.obs, self.info, self.last_step, self.angle_deg = obs, info, None, 0.0
            body = info["pick_bodies"][0]
            pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.env.client)
            self._base_pose = (body, pos, quat_to_yaw(quat))
            goals = parse_instruction(info["instruction"], task)
            self.pick_phrase, self.place_phrase = goals.pick, goals.place
            self._recompute(scene=True)
        return self._guard(reset)

    def set_phrases(self, pick: str, place: str) -> bool:
        """Ask about other objects: recompute the maps for these phrases. False on bad input."""
        def apply():
            for role, phrase in (("pick", pick), ("place", place)):
                if not isinstance(phrase, str) or not phrase.strip():
                    raise ValueError(f"the {role} phrase is empty: name an object, e.g. "
                                     f"'{'red block' if role == 'pick' else 'blue bowl'}'")
            self.pick_phrase, self.place_phrase = " ".join(pick.split()), " ".join(place.split())
            self._recompute()
        return self._guard(apply)

    def set_instruction(self, instruction: str) -> bool:
        """Parse a whole instruction (the task's template) into the two phrases, then ``set_phrases``."""
        try:
            goals = parse_instruction(instruction, self.task)
        except ValueError as err:
            self.error = str(err)
            return False
        return self.set_phrases(goals.pick, goals.place)

    def rotate_object(self, degrees: float) -> bool:
        """Turn the picked object to ``degrees`` about world z relative to its pose at reset (in
        place, no physics step), re-render the cameras and recompute maps and action."""
        def apply():
            if self.last_step is not None:
                raise RuntimeError("the scene has changed since the reset (an action ran); "
                                   "choose a task and seed again to rotate the object")
            body, pos, yaw = self._base_pose
            p.resetBasePositionAndOrientation(body, pos, yaw_to_quat(yaw + np.deg2rad(degrees)),
                                              physicsClientId=self.env.client)
            self.angle_deg = float(degrees)
            self.obs, self.info = self.env.render(), self.env.info()
            self._recompute(scene=True)
        return self._guard(apply)

    def run_action(self) -> bool:
        """Execute the current argmax action; the replay of the motion becomes ``scene_html``."""
        def apply():
            if self.env.done:
                raise RuntimeError("this episode is over; choose a task and seed to start a new one")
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
            self._recompute()
        return self._guard(apply)

    # ----- derived ---------------------------------------------------------------------------
    @property
    def status(self) -> str:
        """One line for the app: the scene, the phrases, the last step's result."""
        line = f"{self.task} seed {self.seed} ({self.split}): pick '{self.pick_phrase}', place '{self.place_phrase}'"
        if self.angle_deg:
            line += f", object turned {self.angle_deg:.0f} deg"
        if self.last_step is not None:
            s = self.last_step
            line += f" | last step reward {s.reward:.2f}, total {s.total_reward:.2f}"
            line += f", failed: {s.failure}" if s.failure else ""
            line += ", episode done" if s.done else ""
        return line

    def pick_object_cells(self) -> np.ndarray:
        """(H, W) bool: cells of the top-down map showing the picked object (segmentation)."""
        return self.obs.top_down.segmentation == self._base_pose[0]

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
            except (ValueError, RuntimeError, KeyError, IndexError) as err:
                self.error = f"{type(err).__name__}: {err}"
        self.notes = [str(w.message) for w in caught]
        return self.error is None

    def _recompute(self, scene: bool = False) -> None:
        self.decision = self.agent.decide_phrases(self.obs, self.pick_phrase, self.place_phrase, show_relevancy=True)
        colormap = self.obs.top_down.colormap
        self.relevancy_png = to_png(relevancy_figure(colormap, self.decision.relevancy,
                                                     f"relevancy maps, seed {self.seed}"))
        a = self.decision.action
        self.actions_png = to_png(action_maps_figure(
            colormap, {"GEM" if self.agent.policy.kind == "gem" else self.agent.policy.kind: self.decision},
            f"pick yaw {np.rad2deg(a.pick.yaw):.0f} deg, place yaw {np.rad2deg(a.place.yaw):.0f} deg"))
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
    test seeds."""
    from ..sim.rollout import collect
    from ..training.run import TrainSpec, train
    from ..training.trainer import TrainConfig

    out = Path(out)
    collect(task, "train", n_demos, out / "data", progress=progress)
    train(TrainSpec((task,), n_demos, n_val=0), out / "data", out / "gem.ckpt",
          TrainConfig(steps=steps, batch_size=batch_size, val_every=0, checkpoint_every=0), progress=progress)
    return load_agent(out / "gem.ckpt")


class PlaygroundApp:
    """The ipywidgets shell around a ``Playground``: every handler calls one callback, then ``refresh``."""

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
        self.relevancy = w.Image(format="png")
        self.actions = w.Image(format="png")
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
        self.scene.value = iframe(pg.scene_html)
        text = html_lib.escape(pg.status)
        if pg.error:
            text += f'<br><b style="color: #c62828">{html_lib.escape(pg.error)}</b>'
        for note in pg.notes:
            text += f'<br><i style="color: #8d6e00">{html_lib.escape(note)}</i>'
        self.status.value = text


__all__ = ["Playground", "PlaygroundApp", "StepResult", "iframe", "train_small_agent"]
