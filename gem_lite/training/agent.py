"""The agent: (observation, instruction) -> a pick pose and a place pose for the simulator.

An ``Agent`` is a trained policy plus the relevancy extractor it was trained with (backend,
ablation-dependent ``RelevancyConfig``, crop database of the training demonstrations). It computes
exactly the inputs training saw (``data.observation_inputs``), takes the argmax of the pick map,
then of the place map conditioned on that pick, and turns both into tool poses
(``models.maps_to_action``). It is a ``sim.rollout`` policy: ``agent(obs, info) -> Action``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError
from ..io import load_torch
from ..models import maps_to_action
from ..clip.backends import load_backend
from ..relevancy.extractor import RelevancyConfig, RelevancyExtractor, RelevancyMaps
from ..relevancy.language import parse_instruction
from ..relevancy.visual import CropDatabase
from ..perception.action import Action
from ..sim.tasks import make_task
from .data import phrase_inputs
from .policies import Policy, policy_from_description
from .trainer import CheckpointMismatchError


@dataclass
class Decision:
    """Everything behind one action (notebooks and the playground draw these).

    inputs: the model inputs, each with a batch dim of 1. relevancy: the maps (None for the
    baselines). pick_map: (n_pick, H, W) logits. place_map: (n, H, W) logits, given the pick.
    """

    inputs: dict
    relevancy: RelevancyMaps | None
    pick_map: torch.Tensor
    place_map: torch.Tensor
    action: Action


def task_family(task: str) -> str:
    """'put-block-in-bowl-unseen-colors' -> 'put-block-in-bowl' (a model trained on one variant
    may be evaluated on the others: that is the seen/unseen test)."""
    return make_task(task).name


class Agent:
    """policy + extractor (see the module docstring). tasks: the tasks it was trained on."""

    def __init__(self, policy: Policy, extractor: RelevancyExtractor, tasks: tuple[str, ...] = ()):
        self.policy, self.extractor, self.tasks = policy, extractor, tuple(tasks)
        self.device = next(policy.parameters()).device

    def check_task(self, task: str) -> None:
        """Raise if ``task`` is not (a variant of) a task this agent was trained on."""
        trained = {task_family(t) for t in self.tasks}
        if self.tasks and task_family(task) not in trained:
            raise InputError(f"this model was trained on {', '.join(self.tasks)}, not on {task!r}; "
                             f"train one for it with gem-lite train --task {task}")

    def decide(self, obs, instruction: str, task: str | None = None) -> Decision:
        """The maps and the action for ``instruction`` in observation ``obs``."""
        goals = parse_instruction(instruction, task)
        return self.decide_phrases(obs, goals.pick, goals.place)

    def decide_phrases(self, obs, pick: str, place: str, show_relevancy: bool = False) -> Decision:
        """``decide`` with the two phrases given directly. show_relevancy: compute the relevancy
        maps for display even when the policy does not read them (the baselines)."""
        p = self.policy
        inputs, maps = phrase_inputs(obs, pick, place, self.extractor, p.needs_relevancy, p.needs_dense)
        if maps is None and show_relevancy:
            maps = self.extractor.maps(obs, pick, place)
        inputs = {k: v[None].to(self.device) for k, v in inputs.items()}
        pick_map, place_map = p.maps(inputs)
        action = maps_to_action(pick_map.cpu(), place_map.cpu(), obs.top_down.heightmap, obs.top_down.grid)
        return Decision(inputs, maps, pick_map.cpu(), place_map.cpu(), action)

    def episode(self):
        """Context for the steps of one episode (``sim.rollout.run_episode`` enters it): the extractor
        encodes each crop once per episode (``RelevancyExtractor.episode``)."""
        return self.extractor.episode()

    def __call__(self, obs, info: dict) -> Action:
        self.check_task(info["task"])
        return self.decide(obs, info["instruction"], info["task"]).action


def load_agent(path: str | Path, device: str = "cpu", backend=None) -> Agent:
    """Rebuild the agent saved by ``training.run.train`` (policy weights, relevancy settings,
    crop database). Raises FileNotFoundError / CheckpointMismatchError with what to do."""
    path = Path(path)
    state = load_torch(path, "checkpoint", f"pass the --out file of gem-lite train, or train one with "
                                           f"gem-lite train ... --out {path}")
    if not isinstance(state, dict) or not {"policy", "model"} <= set(state):
        raise CheckpointMismatchError(f"{path} is a torch file but not a gem_lite checkpoint; pass the --out "
                                      "file of gem-lite train")
    if "run" not in state:
        raise CheckpointMismatchError(f"{path} is a bare trainer checkpoint without the run record "
                                      "(tasks, relevancy, crop database); train with gem-lite train")
    policy = policy_from_description(state["policy"])
    try:
        policy.load_state_dict(state["model"])
    except RuntimeError as err:
        raise CheckpointMismatchError(f"{path}: the weights do not fit the model it describes ({err})") from err
    policy.to(device)
    run = state["run"]
    backend = backend or load_backend(state["policy"]["backend"], device)
    if backend.name != state["policy"]["backend"]:
        raise CheckpointMismatchError(f"{path} was trained with relevancy backend {state['policy']['backend']!r}, "
                                      f"not {backend.name!r}")
    database = None if run["database"] is None else CropDatabase.from_state(run["database"])
    extractor = RelevancyExtractor(backend, RelevancyConfig.from_dict(run["relevancy"]), database)
    return Agent(policy, extractor, tuple(run["tasks"]))


__all__ = ["Agent", "Decision", "load_agent", "task_family"]
