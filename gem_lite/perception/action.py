"""The interface between the method and the benchmark: an ``Action`` is two suction tool poses.

The models produce it (``gem_lite.models.maps_to_action``), the simulator executes it
(``gem_lite.sim.primitives``), the datasets store it (``to_dict`` / ``from_dict``). Frames: world
metres, yaw in radians about world z (conventions in ``perception.geometry``).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Pose:
    """A suction tool pose: position (3,) metres in the world frame and yaw (rad) about world z."""

    position: tuple[float, float, float]
    yaw: float = 0.0

    def to_dict(self) -> dict:
        return {"position": [float(v) for v in self.position], "yaw": float(self.yaw)}

    @staticmethod
    def from_dict(d: dict) -> "Pose":
        return Pose(tuple(d["position"]), float(d["yaw"]))


@dataclass(frozen=True)
class Action:
    """One step: where to pick and where to place (tool poses).

    Pick-and-place: the object turns with the tool, its yaw changes by ``place.yaw - pick.yaw``.
    Push: ``pick`` is the push start and ``place`` the push end; z and both yaws are ignored (the
    push runs at a fixed height and the spatula always faces the push direction).
    """

    pick: Pose
    place: Pose

    def to_dict(self) -> dict:
        return {"pick": self.pick.to_dict(), "place": self.place.to_dict()}

    @staticmethod
    def from_dict(d: dict) -> "Action":
        return Action(Pose.from_dict(d["pick"]), Pose.from_dict(d["place"]))
