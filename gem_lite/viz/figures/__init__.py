"""Matplotlib figures, one module per stage; every function draws, returns the figure, computes nothing.

    scene       notebook 01: camera views, top-down maps, task gallery, episodes
    relevancy   notebooks 02-03: patch grid, maps, point cloud, hit rates, crops, sweeps, one scene scored
    models      notebook 04: kernel stacks, action maps (the one drawer), argmax tracks, equivariance errors
    training    notebooks 05-07: labels, augmentation, learning curves, decisions, scores
    generalisation  notebook 08: the study poses, the object set, the multi-table union and its maps

The conventions every figure follows (top-down origin: world +y up, +x right; extents; marks) are
stated once, in ``style``.
"""
from .style import TOP_DOWN_ORIGIN, show_top_down, to_rgb, world_extent
from .scene import plot_episode, plot_task_gallery, plot_top_down, plot_views
from .relevancy import (plot_crop_gallery, plot_crop_sources, plot_maps, plot_patch_grid, plot_point_cloud,
                        plot_rates, plot_retrieval, plot_scene_relevancy, plot_sweeps)
from .models import (draw_action_map, draw_pose, plot_action_map, plot_argmax_track, plot_errors,
                     plot_kernel_stack, plot_report_bars)
from .training import (action_maps_figure, augmentation_figure, draw_labels, draw_sample,
                       language_kernels_figure, learning_curve_figure, loss_figure, relevancy_figure,
                       sample_efficiency_figure, scores_figure, show_map, to_png, turns_figure)
from .generalisation import multi_table_figure, plot_object_set, plot_study_poses
