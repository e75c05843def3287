"""Seeing motion: an interactive 3D player (pythreejs) and static matplotlib figures.

- ``MotionPlayer``     a widget that plays one or several motions side by side in 3D.
- ``plot_skeleton``    one pose as a stick figure (2D views or 3D).
- ``plot_frames``      a strip of stick figures along a clip.
- ``plot_gait_strip``  the gait seen from the side, every 0.2 s, the travel kept, left blue and right red.
- ``plot_trajectory``  a top view of root paths, with facing arrows.
- ``plot_frame_axes``  draw a (canonical) frame's axes.
- ``save_gif``         write a clip as an animated GIF.

``given_frames`` (everywhere): frames before it are grey ("given"), later ones red
("generated"), the colouring of the paper's user study.
"""

from .colors import GENERATED_RED, GIVEN_GREY, PALETTE
from .player import MotionPlayer
from .plots import (
    figure_image,
    plot_frame_axes,
    plot_frames,
    plot_gait_strip,
    plot_skeleton,
    plot_trajectory,
    save_gif,
)

__all__ = [
    "MotionPlayer",
    "plot_skeleton",
    "plot_frames",
    "plot_gait_strip",
    "plot_trajectory",
    "plot_frame_axes",
    "save_gif",
    "figure_image",
    "GIVEN_GREY",
    "GENERATED_RED",
    "PALETTE",
]
