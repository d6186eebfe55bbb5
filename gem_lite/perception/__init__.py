"""Camera models, back-projection and top-down fusion (numpy only; no simulator inside)."""
from .cameras import CameraConfig, backproject, realsense_rig
from .geometry import AGENT_BOUNDS, DEFAULT_GRID, PIXEL_SIZE, TASK_BOUNDS, Grid
from .observation import CameraView, Observation, TopDown

__all__ = ["AGENT_BOUNDS", "DEFAULT_GRID", "PIXEL_SIZE", "TASK_BOUNDS", "CameraConfig", "CameraView",
           "Grid", "Observation", "TopDown", "backproject", "realsense_rig"]
