"""Matplotlib figures, one module per stage; every function draws, returns the figure, computes nothing.

    scene       notebook 01: camera views, top-down maps, task gallery, episodes
    relevancy   notebooks 02-03: patch grid, maps, point cloud, hit rates, crops, sweeps
    models      notebook 04: kernel stacks, action maps, argmax tracks, equivariance errors
    training    notebooks 05-07: labels, augmentation, learning curves, decisions, scores

The conventions every figure follows (origin, extents, marks) are stated once, in ``style``.
"""
from .style import to_rgb, world_extent
from .scene import plot_episode, plot_task_gallery, plot_top_down, plot_views
from .relevancy import (plot_crop_gallery, plot_crop_sources, plot_maps, plot_patch_grid, plot_point_cloud,
                        plot_rates, plot_retrieval, plot_sweeps)
from .models import plot_action_map, plot_argmax_track, plot_errors, plot_kernel_stack, plot_report_bars
from .training import (action_maps_figure, augmentation_figure, draw_action_map, draw_labels, draw_pose,
                       draw_sample, learning_curve_figure, map_argmax, relevancy_figure,
                       sample_efficiency_figure, scores_figure, show_map, to_png)

