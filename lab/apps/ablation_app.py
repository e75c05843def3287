"""The ablation app of notebook 08: sliders for the four knobs, a seed range and a Train button
over ``lab.runs.ablation`` (each configuration trained from every seed, cached, tabled, plotted,
its rollouts played)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import ipywidgets as W
import torch
from IPython.display import Markdown, display

from ..runs.ablation import (
    CACHE_DIR,
    DEFAULT_SEEDS,
    KL_LABELS,
    AblationConfig,
    load_rollout,
    plot_rows,
    rows_to_markdown,
    run_seeds,
)
from ..viz import MotionPlayer, figure_image

__all__ = ["AblationApp"]


class AblationApp:
    """Sliders + dropdowns + a seed range + a Train button; each configuration is trained from
    every seed of the range, its first seed's rollouts are played, and it is added to a running
    table and plot.

    ``app.widget`` is the ipywidgets box to display; ``app.train()`` is what the button calls
    (it also returns the configuration's rows, one per seed, so a notebook can call it directly).
    ``base`` sets the run sizes.
    """

    def __init__(self, base: AblationConfig | None = None, cache_dir: Path | str | None = CACHE_DIR,
                 seeds: tuple[int, int] = (DEFAULT_SEEDS[0], DEFAULT_SEEDS[-1])):
        self.base = base or AblationConfig()
        self.cache_dir = cache_dir
        self.rows: list[dict] = []
        b = self.base
        self.alpha = W.FloatSlider(value=b.alpha, min=0.0, max=0.99, step=0.01, description="α", readout_format=".2f")
        self.lambda_kl = W.FloatLogSlider(value=b.lambda_kl, base=10, min=-3, max=3, step=0.5, description="λ_KL",
                                          readout_format=".3g")
        self.kl = W.Dropdown(options=[(label, k) for k, label in KL_LABELS.items()], value=b.kl, description="KL")
        self.cell = W.Dropdown(options=[("GRU", "gru"), ("LSTM", "lstm")], value=b.cell, description="cell")
        # the training seeds, a range of at least two: one run cannot tell a knob from seed noise
        self.seeds = W.IntRangeSlider(value=seeds, min=0, max=9, step=1, description="seeds")
        self.seeds.observe(self._keep_two_seeds, names="value")
        self.button = W.Button(description="Train", button_style="primary", icon="play")
        self.button.on_click(self._on_click)
        self.log = W.Output()
        self.player = W.Output()
        self.table = W.Output()
        self.plot = W.Output()
        self.widget = W.VBox([W.HBox([W.VBox([self.alpha, self.lambda_kl, self.seeds]), W.VBox([self.kl, self.cell]),
                                      self.button]), self.log, self.player, self.table, self.plot])

    def _keep_two_seeds(self, change) -> None:
        lo, hi = change["new"]
        if lo == hi:
            self.seeds.value = (lo, hi + 1) if hi < self.seeds.max else (lo - 1, hi)

    def _on_click(self, _button) -> None:
        try:
            self.train()
        except Exception as e:  # a widget callback has nowhere to raise to: say it in the log
            with self.log:
                print(f"training failed: {type(e).__name__}: {e}")

    def config(self) -> AblationConfig:
        """The configuration the widgets show (seed: the first of the range)."""
        return replace(self.base, alpha=self.alpha.value, lambda_kl=self.lambda_kl.value, kl=self.kl.value,
                       cell=self.cell.value, seed=self.seeds.value[0])

    def seed_list(self) -> tuple[int, ...]:
        lo, hi = self.seeds.value
        return tuple(range(lo, hi + 1))

    def train(self) -> list[dict]:
        """Train (or fetch from the cache) the configuration the widgets show from each seed of
        the range; update the views. Returns its rows, one per seed."""
        cfg = self.config()
        self.button.disabled = True
        done: list[str] = []  # how each seed's run ended: what the log keeps once they all have

        def log(line: str) -> None:
            if not line.endswith("training ..."):
                done.append(line)
            print(line)

        try:
            self.log.clear_output()
            with self.log:  # the training's progress bars show here too
                rows = run_seeds(cfg, self.seed_list(), self.cache_dir, progress=True, log=log)
            self.log.clear_output()
            with self.log:
                print("\n".join(done))
        finally:
            self.button.disabled = False
        keys = {r["key"] for r in rows}
        self.rows = [r for r in self.rows if r["key"] not in keys] + rows
        motions = [m for m in load_rollout(rows[0], self.cache_dir or CACHE_DIR) if torch.isfinite(m.trans).all()]
        self.player.clear_output()
        with self.player:
            if motions:
                print(f"seed {rows[0]['seed']}'s rollouts, {len(motions[0]) / cfg.fps:g} s of each "
                      "(frame 0 is the real clip's):")
                display(MotionPlayer(motions, labels=[m.name for m in motions], given_frames=1, width=640, height=300))
            else:
                print("every rollout of this run diverged (non-finite): nothing to play")
        self.table.clear_output()
        with self.table:
            display(Markdown(rows_to_markdown(self.rows)))
        # a bare Figure shown as an image: pyplot's figure manager (and its automatic redraw, which raced
        # with this callback and showed a log-axis ValueError in a browser) is not involved
        axes = plot_rows(self.rows, at=cfg)
        self.plot.clear_output(wait=True)
        with self.plot:
            display(figure_image(axes[0, 0].figure))
        return rows
