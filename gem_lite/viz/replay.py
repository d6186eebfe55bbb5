"""Self-contained HTML replays of episodes: re-run an episode from its seed and actions in the
simulator (deterministic) with the server-less meshcat recorder hooked into the physics loop."""
from __future__ import annotations

from pathlib import Path

from ..io import atomic_write_bytes
from ..sim.dataset import Episode
from ..sim.env import EnvConfig, Environment
from ..perception.action import Action
from ..sim.rollout import seed_everything
from .recorder import MeshcatRecorder


def replay_html(task: str, seed: int, split: str, actions: list[Action], path: str | Path | None = None,
                env_config: EnvConfig = EnvConfig(), env: Environment | None = None) -> tuple[str, list[float]]:
    """Re-run ``actions`` from the scene of (task, seed, split) and record it.

    Returns (HTML page, rewards obtained in the replay, which equal the original ones since the
    simulator is deterministic); writes the page to ``path`` if given.
    """
    own = env is None
    env = Environment(env_config) if own else env
    try:
        seed_everything(seed)
        env.reset(task, seed, split)
        recorder = MeshcatRecorder(env.client, fps=env.config.hz / env.config.frame_every)  # real time
        recorder.capture()
        env.frame_callbacks.append(recorder.capture)
        rewards = []
        for action in actions:
            if env.done:
                break
            rewards.append(env.step(action)[1])
        recorder.capture()
        env.frame_callbacks.remove(recorder.capture)
        page = recorder.to_html(title=f"gem_lite replay: {task} seed {seed}")
        if path is not None:
            atomic_write_bytes(path, page.encode("utf-8"))
        return page, rewards
    finally:
        if own:
            env.close()


def replay_episode(episode: Episode, path: str | Path | None = None, **kwargs) -> tuple[str, list[float]]:
    """HTML replay of a stored demonstration (see ``replay_html``)."""
    m = episode.meta
    return replay_html(m["task"], m["seed"], m["split"], episode.actions, path, **kwargs)
