"""The simulated tabletop: pybullet world, UR5-like suction arm, benchmark tasks, oracle, datasets."""
from .env import EnvConfig, Environment, SceneError
from .oracle import OracleFailure, oracle_action
from .rollout import EvalResult, Oracle, collect, evaluate, run_episode
from .tasks import TASKS, make_task, task_names

__all__ = ["TASKS", "EnvConfig", "Environment", "EvalResult", "Oracle", "OracleFailure", "SceneError",
           "collect", "evaluate", "make_task", "oracle_action", "run_episode", "task_names"]
