"""The rating widget of the naturalness study (notebook 09): the 3D player for one clip, 0-5
buttons and "next"; every rating is appended at once to the rater's CSV (``lab.eval.study``)."""

from __future__ import annotations

import os
from pathlib import Path

import ipywidgets as widgets
from IPython.display import display

from ..eval.study import RATER_ID_RE, Rating, Study, append_ratings, rated_by
from ..viz import MotionPlayer

__all__ = ["RatingWidget"]


class RatingWidget:
    """One rater's session: the 3D player for the clip (grey = given, red = generated),
    buttons 0-5, and "next", which appends the rating to ``csv_path`` straight away.

    Clips come in the rater's own order (``Study.order_for``); clips this rater already
    rated in the file are skipped, so a session can be resumed. Display ``widget.view``.
    """

    LABELS = (("0: could not play", 0), ("1: unnatural", 1), ("2", 2), ("3", 3), ("4", 4),
              ("5: very natural", 5))

    def __init__(self, study: Study, csv_path: str | os.PathLike, rater_id: str, **player_kwargs):
        if not RATER_ID_RE.fullmatch(rater_id):
            raise ValueError(f"rater id {rater_id!r} is not 1-64 ASCII letters, digits or _ . @ + -")
        self.study, self.csv_path, self.rater_id = study, Path(csv_path), rater_id
        self.player_kwargs = {"height": 360, "width": 640, **player_kwargs}
        done = rated_by(self.csv_path, study, rater_id)
        self.queue = [c for c in study.order_for(rater_id) if c not in done]
        self.total, self.player = len(study.ids), None
        # buttons as wide as their labels, on one row (at the default fixed width "5: very natural" wrapped
        # under "0" in a browser)
        self.buttons = widgets.ToggleButtons(options=self.LABELS, value=None, description="score",
                                             style={"button_width": "auto"},
                                             layout=widgets.Layout(flex_flow="row nowrap", width="auto"))
        self.next_button = widgets.Button(description="next", button_style="primary", disabled=True)
        self.status = widgets.HTML()
        self.buttons.observe(lambda ch: setattr(self.next_button, "disabled", ch["new"] is None), "value")
        self.next_button.on_click(self._on_next)
        self.view = widgets.VBox([self.status])
        self._show()

    @property
    def current(self) -> str | None:
        """The clip id on screen (None when every clip is rated)."""
        return self.queue[0] if self.queue else None

    def _show(self) -> None:
        cid = self.current
        if cid is None:
            self.player = None
            self.status.value = f"<b>All {self.total} clips rated — thank you, {self.rater_id}.</b>"
            self.view.children = [self.status]
            return
        clip = self.study.clip(cid)
        rated = self.total - len(self.queue)
        self.status.value = (f"<b>{self.rater_id}</b>: clip {rated + 1} of {self.total}. How natural is the "
                             "motion? (grey: given frames, red: generated)")
        self.player = MotionPlayer(self.study.motion(cid), labels=["clip"], given_frames=clip.given_frames,
                                   **self.player_kwargs)
        self.buttons.value = None
        self.view.children = [self.status, self.player,
                              widgets.HBox([self.buttons, self.next_button],
                                           layout=widgets.Layout(flex_flow="row nowrap", align_items="center"))]

    def _on_next(self, _button) -> None:
        """The "next" button. A double click sends a second click before the browser has seen the
        button disabled for the next clip: with no score chosen yet, that click is ignored (raised
        in a callback, its error would only reach JupyterLab's log console)."""
        if self.current is not None and self.buttons.value is not None:
            self.submit()

    def submit(self, score: int | None = None) -> Rating:
        """Record ``score`` (default: the selected button) for the current clip; show the next."""
        if self.current is None:
            raise RuntimeError("every clip is already rated")
        score = self.buttons.value if score is None else score
        if score is None:
            raise ValueError("choose a score 0-5 first")
        r = Rating(self.rater_id, self.current, int(score), Rating.now())
        append_ratings(self.csv_path, self.study, [r])
        self.queue.pop(0)
        self._show()
        return r

    def _ipython_display_(self):
        display(self.view)
