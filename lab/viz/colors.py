"""Colours shared by the 3D player and the matplotlib figures."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["GIVEN_GREY", "GENERATED_RED", "PALETTE", "LEFT_BLUE", "RIGHT_RED", "MIDDLE_BLACK", "as_given_list",
           "frame_colors", "labels_and_colors"]

# The paper's user study (App. A.3) paints given frames grey and generated frames red.
GIVEN_GREY = "#8c8c8c"
GENERATED_RED = "#d62728"
# the gait strip tells the body's sides apart: left limbs blue, right limbs red, the spine and head black
LEFT_BLUE, RIGHT_RED, MIDDLE_BLACK = "#1f5fbf", "#d02020", "#222222"
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#bcbd22", "#e377c2")


def labels_and_colors(names: Sequence[str | None], labels: Sequence[str] | None, colors: Sequence[str] | None,
                      who: str) -> tuple[list[str], list[str]]:
    """One label and one colour per motion (``names``: their ``Motion.name``s): the given ones, or
    by default each motion's name (else "motion i") and the palette in turn. ``who`` names the
    caller in the error where the counts differ."""
    n = len(names)
    labels = [name or f"motion {i}" for i, name in enumerate(names)] if labels is None else list(labels)
    colors = [PALETTE[i % len(PALETTE)] for i in range(n)] if colors is None else list(colors)
    if len(labels) != n or len(colors) != n:
        raise ValueError(f"{who}: got {n} motions but {len(labels)} labels and {len(colors)} colors")
    return labels, colors


def as_given_list(given_frames: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    """Normalise the ``given_frames`` option to one entry (int >= 0 or None) per motion."""
    if given_frames is None:
        return [None] * n
    if isinstance(given_frames, int):
        given = [given_frames] * n
    else:
        given = list(given_frames)
        if len(given) != n:
            raise ValueError(f"given_frames: expected one entry per motion ({n}), got {len(given)}")
    for g in given:
        if g is not None and (not isinstance(g, int) or isinstance(g, bool) or g < 0):
            raise ValueError(f"given_frames entries must be non-negative ints or None, got {g!r}")
    return given


def frame_colors(num_frames: int, color: str, given: int | None) -> list[str]:
    """Colour of each frame: ``color`` everywhere, or grey before ``given`` and red after."""
    if given is None:
        return [color] * num_frames
    return [GIVEN_GREY if f < given else GENERATED_RED for f in range(num_frames)]
