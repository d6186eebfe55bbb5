"""The switches for the paper's ablations (Table III, "Ablation Study in Simulation"), in one place.

Each field names its Table III row. Two kinds:

* model switches, read by ``PickModule`` / ``PlaceModule``: ``no_relevancy``,
  ``no_steerable_kernel``, ``no_steerable_pick_kernel``, ``no_language_kernel``;
* relevancy-input switches, read by whoever computes the relevancy maps (``relevancy_views`` and
  ``use_visual_relevancy`` say which map to hand the model); the model itself is unchanged.

The remaining Table III row, "CLIP -> Ground DINO", swaps the relevancy backend and is not a model
switch. Table IV ("w.o Visual Relevancy Map" in the real world) is the same switch as here.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..config import ConfigBase
from ..errors import InputError


@dataclass(frozen=True)
class Ablation(ConfigBase):
    """All False = the full GEM model."""

    no_relevancy: bool = False
    """Table III "w.o Relevancy Map": A(o, l) is used as is, not multiplied by R (pick and place)."""
    no_multiview_relevancy: bool = False
    """Table III "w.o Multi-view Relevancy": R comes from the top-down view only (relevancy code)."""
    no_visual_relevancy: bool = False
    """Table III "w.o Visual Relevancy Map": R is the textual map only, no crop database (relevancy code)."""
    no_steerable_kernel: bool = False
    """Table III "w.o Steerable Kernel": neither module steers its kernel. The pick kernel psi(l) and
    the place kernel (psi of the pick window) are each copied n times, not rotated, so all n angle
    channels of both maps are equal (Eqs. 4 and 5 no longer hold; every pick has yaw 0 and every place
    turns the held object by 0)."""
    no_steerable_pick_kernel: bool = False
    """Not in the paper: only the pick kernel is copied, not rotated; the place kernels still turn,
    so the place yaw (relative to the pick's) can still line the object up. The kit's first reading
    of the Table III row, kept because it was measured (``results/README.md``)."""
    no_language_kernel: bool = False
    """Table III "w.o Lan-cond Kernel": the pick kernel is one learned static (C, k, k) kernel,
    rotated as usual, instead of psi(l)."""

    @property
    def relevancy_views(self) -> str:
        """"multi" (fused from every camera, the paper's default) or "single" (top-down only)."""
        return "single" if self.no_multiview_relevancy else "multi"

    @property
    def use_visual_relevancy(self) -> bool:
        """Whether the relevancy code fuses the visual (crop-database) map into R."""
        return not self.no_visual_relevancy

    @property
    def steers_pick(self) -> bool:
        """Whether the pick kernel stack is psi(l) rotated n times (Sec. III-B) or n copies."""
        return not (self.no_steerable_kernel or self.no_steerable_pick_kernel)

    @property
    def steers_place(self) -> bool:
        """Whether the place kernel stack is the pick window's psi rotated n times or n copies."""
        return not self.no_steerable_kernel

    @property
    def multiplies_relevancy(self) -> bool:
        """Whether the model multiplies its UNet features by R (Fig. 3, the circled x)."""
        return not self.no_relevancy


TABLE_III_ROWS: dict[str, Ablation] = {
    "Ours": Ablation(),
    "w.o Relevancy Map": Ablation(no_relevancy=True),
    "w.o Multi-view Relevancy": Ablation(no_multiview_relevancy=True),
    "w.o Visual Relevancy Map": Ablation(no_visual_relevancy=True),
    "w.o Steerable Kernel": Ablation(no_steerable_kernel=True),
    "w.o Lan-cond Kernel": Ablation(no_language_kernel=True),
}
"""Table III row label -> the switches that reproduce it (for sweeps and notebooks)."""


def ablation_names() -> list[str]:
    """CLI names of the single switches: 'none' (full GEM), 'no-relevancy', 'no-multiview-relevancy', ..."""
    from dataclasses import fields

    return ["none"] + [f.name.replace("_", "-") for f in fields(Ablation)]


def ablation_from_name(name: str) -> Ablation:
    """'no-visual-relevancy' -> Ablation(no_visual_relevancy=True); 'none' -> the full model."""
    if name not in ablation_names():
        raise InputError(f"unknown ablation {name!r}; choose one of {', '.join(ablation_names())}")
    return Ablation() if name == "none" else Ablation(**{name.replace("-", "_"): True})
