"""GEM's equivariant models: language steerable kernels, f_pick, f_place, ablations, baselines.

| Paper                                   | Code                                          |
|-----------------------------------------|-----------------------------------------------|
| rotation group {2 pi i / n}, Psi (III-B) | ``rotation.rotation_stack``, ``soft_disk_mask`` |
| kernel-feature cross-correlation (Eq. 7) | ``rotation.correlate`` (conv2d or FFT)        |
| psi(l), kappa(l) (III-B, Eq. 6)          | ``LanguageKernel``, ``SteerableKernel``        |
| UNet A with text at the bottleneck       | ``UNet``                                      |
| f_pick (Fig. 3, Eq. 4)                   | ``PickModule``                                |
| f_place (Eq. 5)                          | ``PlaceModule``                               |
| Table III ablations                      | ``Ablation``, ``TABLE_III_ROWS``              |
| baselines (Table I)                      | ``TransporterLanPick/Place``, ``CLIPortPick/Place`` |
| measured symmetry                        | ``check_equivariance`` -> ``EquivarianceReport`` |
| its mutation control, absolute argmax    | ``with_angle_offset``, ``track_argmax``        |
| training loss (cross-entropy, native map) | ``module.logits`` + ``action_map_loss``         |
"""
from .ablations import TABLE_III_ROWS, Ablation, ablation_from_name, ablation_names
from .actions import action_index, action_map_loss, decode_action, maps_to_action, pick_pose, place_pose, pose_to_action
from .baselines import BaselineConfig, CLIPortPick, CLIPortPlace, TransporterLanPick, TransporterLanPlace
from .equivariance import (AngleOffsetKernel, EquivarianceReport, check_equivariance, check_pick_equivariance,
                           check_place_equivariance, small_pick_config, small_place_config, track_argmax,
                           with_angle_offset)
from .pick import PickConfig, PickModule
from .place import PlaceConfig, PlaceModule, crop_rotation_stack
from .rotation import correlate, rotation_stack, soft_disk_mask
from .steerable_kernel import LanguageKernel, SteerableKernel, StaticKernel, steerable_kernel
from .unet import UNet

__all__ = ["TABLE_III_ROWS", "Ablation", "AngleOffsetKernel", "BaselineConfig", "CLIPortPick", "CLIPortPlace", "TransporterLanPick",
           "TransporterLanPlace", "EquivarianceReport", "ablation_from_name", "ablation_names", "LanguageKernel", "PickConfig", "PickModule",
           "PlaceConfig", "PlaceModule", "StaticKernel", "SteerableKernel", "UNet", "action_index", "action_map_loss",
           "check_equivariance", "check_pick_equivariance", "check_place_equivariance", "correlate",
           "crop_rotation_stack", "decode_action", "maps_to_action", "pick_pose", "place_pose", "pose_to_action",
           "rotation_stack", "small_pick_config", "small_place_config", "soft_disk_mask", "steerable_kernel",
           "track_argmax", "with_angle_offset"]
