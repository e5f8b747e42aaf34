"""Plots and animations of environments, trajectories and rollouts (matplotlib, Pillow).

- :func:`plot_trajectories`: the env's map (``env.unwrapped.draw(ax)``) with
  trajectories overlaid, coloured by mode (or style, or success).
- :func:`figure_for`: a figure of map panels sized to the map (no empty bands).
- :func:`draw_map`: the env's map alone, without the hairlines antialiasing leaves between its shapes.
- :func:`frames_of`: the rendered frames of one seeded episode.
- :func:`save_gif` / :func:`save_png`: write frames with Pillow; :func:`rollout_gif`: one seeded episode as a GIF.
- :mod:`course_il.viz.heads`: a policy head's action distribution (``plot_mixture``,
  ``plot_joint_histograms``, ``plot_bins_sweep``; imported from there, since they need torch).
"""

from course_il.viz.media import frames_of, rollout_gif, save_gif, save_png
from course_il.viz.plots import color_map, draw_map, figure_for, map_aspect, plot_trajectories

__all__ = ["color_map", "draw_map", "figure_for", "frames_of", "map_aspect", "plot_trajectories", "rollout_gif",
           "save_gif", "save_png"]
