"""Widget-driven rollouts (notebook 06): pick a seed clip and frame, samples, length, seed; Generate.

    app = RolloutApp(lab.models.load_pretrained())
    display(app.widget)
    app.generate()            # what the Generate button calls; also returns the motions

The player shows the real clip from the seed frame on (the ground truth, blue) next to the
samples; in every sample the given seed frames are grey and the generated ones red.
"""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass

import ipywidgets as W
import torch
from IPython.display import display

from ..data import list_samples, load_sample
from ..generate import check_seed, model_fps, rollout, rollout_features, sample_seed, seed_features, to_world
from ..motion import Motion
from ..motion.gravity import GRAVITY, Gravity
from ..viz import MotionPlayer
from ..viz.colors import GENERATED_RED

__all__ = ["RolloutRequest", "make_rollouts", "rollout_each", "RolloutApp", "GROUND_TRUTH_COLOR", "SEED_MAX"]

GROUND_TRUTH_COLOR = "#1f77b4"
SEED_MAX = 2**32 - 1  # the seed box's bound: numpy's seed range, and what a person types


@dataclass
class RolloutRequest:
    """What to generate. Frame numbers count at the model's frame rate."""

    clip: str = "walk"
    seed_frame: int = 0
    prefix_frames: int = 1
    samples: int = 3
    seconds: float = 8.0
    seed: int = 0


def make_rollouts(model, req: RolloutRequest, fps: float | None = None) -> tuple[Motion, list[Motion]]:
    """(ground truth, samples) for ``req``.

    The ground truth is the real clip from ``seed_frame`` on, at most as long as the samples
    (``prefix_frames`` + round(seconds * fps) frames; real clips are short, so usually shorter).
    Raises ValueError (naming the clip) for a seed frame or prefix outside the clip, and for a
    random seed that is not an integer >= 0.
    """

    fps = fps or model_fps(model, 30.0)
    clip = load_sample(req.clip)
    clip = clip.resample(fps) if clip.fps != fps else clip
    T, s, P = len(clip), int(req.seed_frame), int(req.prefix_frames)
    if not (0 <= s and P >= 1 and s + P <= T):
        raise ValueError(f"{req.clip}: seed frames {s}..{s + P - 1} outside the clip's {T} frames at {fps:g} fps")
    if isinstance(req.seed, bool) or not isinstance(req.seed, numbers.Integral) or req.seed < 0:
        raise ValueError(f"random seed must be an integer >= 0, got {req.seed!r}")
    n = max(1, int(round(req.seconds * fps)))
    samples = rollout(model, clip[s : s + P], n, n_samples=int(req.samples), seed=int(req.seed))
    for k, m in enumerate(samples):
        m.name = f"sample {k}"
    truth = clip[s : s + P + n]
    truth.name = f"{req.clip} (real)"
    return truth, samples


def rollout_each(model, seeds: list[Motion], n_frames: int, seed: int = 0, progress: bool = False,
                 gravity: Gravity | None = GRAVITY) -> list[Motion]:
    """One rollout of ``n_frames`` from each of several seed motions, run as one batch.

    Like ``lab.generate.rollout`` with one sample (and for a single seed motion exactly equal to
    it), but every seed has its own canonical frame; all seeds need the same number of frames.
    ``gravity``: as ``rollout``'s (default ``lab.motion.gravity.GRAVITY``; None: the model's raw output).
    Returns one Motion per seed (seed frames first), each in its seed's world frame.
    """

    fps = model_fps(model, 30.0)
    seeds = [m.to(torch.float32) if m.fps == fps else m.to(torch.float32).resample(fps) for m in seeds]
    if not seeds or len({len(m) for m in seeds}) != 1 or len(seeds[0]) < 1:
        raise ValueError(f"rollout_each needs seed motions of one common length >= 1, got {[len(m) for m in seeds]}")
    for m in seeds:
        check_seed(m, "rollout_each")
    model.eval()
    p = next(model.parameters())
    prepared = [seed_features(model, m) for m in seeds]  # (features, frame, lift) per seed
    prefix = torch.stack([f for f, _, _ in prepared]).to(device=p.device, dtype=p.dtype)
    # seed motion k draws the noise of rollout's sample k (so one seed motion equals rollout's)
    gens = [torch.Generator(device=p.device).manual_seed(sample_seed(int(seed), k)) for k in range(len(seeds))]
    floor = [lift - float(frame.origin[2]) for _, frame, lift in prepared]  # as rollout() does
    gen = rollout_features(model, prefix, n_frames, gens, progress=progress, path="auto", gravity=gravity,
                           floor=floor).float().cpu()
    return [to_world(torch.cat([prefix[k].float().cpu(), gen[k]], 0), m, frame, lift, name=m.name)
            for k, (m, (_, frame, lift)) in enumerate(zip(seeds, prepared))]


class RolloutApp:
    """Controls + Generate button + player for rollouts of ``model`` (see the module docstring).

    Attributes: ``widget`` (the box to display), the controls ``clip``, ``seed_frame``,
    ``prefix_frames``, ``samples``, ``seconds``, ``seed``, ``button``; ``player`` (the last
    ``MotionPlayer``), ``truth`` and ``motions`` (the last rollouts).
    """

    def __init__(self, model, request: RolloutRequest | None = None, width: int = 720, height: int = 360):
        self.model, self.width, self.height = model, width, height
        self.fps = model_fps(model, 30.0)
        r = request or RolloutRequest()
        style = {"description_width": "110px"}
        self.clip = W.Dropdown(options=list_samples(), value=r.clip, description="seed clip", style=style)
        self.seed_frame = W.IntSlider(value=r.seed_frame, min=0, max=self._last_frame(r.clip), description="seed frame",
                                      style=style)
        self.prefix_frames = W.IntSlider(value=r.prefix_frames, min=1, max=30, description="given frames", style=style)
        self.samples = W.IntSlider(value=r.samples, min=1, max=6, description="samples", style=style)
        self.seconds = W.FloatSlider(value=r.seconds, min=1.0, max=60.0, step=1.0, description="seconds", style=style)
        # a text box the kernel checks: an IntText's browser side shows "15" for a typed "1.5" and sends 1,
        # and turns 99999999999999999999 into 10^20 (a JavaScript number); here a box holds what is used
        self.seed = W.Text(value=str(r.seed), description="random seed", placeholder=f"0-{SEED_MAX}",
                           tooltip=f"a whole number 0-{SEED_MAX}", continuous_update=False, style=style)
        self._seed = r.seed
        self.seed.observe(self._on_seed, names="value")
        self.button = W.Button(description="Generate", button_style="primary", icon="play")
        self.status = W.Output()
        self.view = W.Output()
        self.clip.observe(self._on_clip, names="value")
        self.button.on_click(self._on_click)
        self.widget = W.VBox([
            W.HBox([W.VBox([self.clip, self.seed_frame, self.prefix_frames]),
                    W.VBox([self.samples, self.seconds, self.seed]), self.button]),
            self.status, self.view,
        ])
        self.player = self.truth = None
        self.motions: list[Motion] = []

    def _last_frame(self, clip: str) -> int:
        m = load_sample(clip)
        return max(0, int(round(m.duration * self.fps)))  # frames at the model's fps, minus one

    def _on_clip(self, change) -> None:
        last = self._last_frame(change["new"])
        self.seed_frame.value = min(self.seed_frame.value, last)
        self.seed_frame.max = last

    def _on_seed(self, change) -> None:
        """Keep what was typed into the seed box if it is a whole number 0..SEED_MAX; otherwise say
        so in the panel and put the last one back, so the box always shows the seed a rollout uses."""
        text = change["new"].strip()
        if re.fullmatch(r"[0-9]{1,10}", text) and int(text) <= SEED_MAX:
            self._seed = int(text)
        else:
            with self.status:
                print(f"random seed {text[:30]!r} is not a whole number 0-{SEED_MAX}; it stays {self._seed}")
        self.seed.value = str(self._seed)  # "007" -> "7"; a refused entry -> the seed before it

    def request(self) -> RolloutRequest:
        """The request the controls show; the prefix is clipped to what the clip has left."""
        s = self.seed_frame.value
        P = max(1, min(self.prefix_frames.value, self._last_frame(self.clip.value) + 1 - s))
        return RolloutRequest(self.clip.value, s, P, self.samples.value, self.seconds.value, self._seed)

    def _on_click(self, _button) -> None:
        """The button: generate, and show a bad request's error in the panel (an exception raised
        in a widget callback would only reach JupyterLab's log console, and the click would seem
        to do nothing)."""
        try:
            self.generate()
        except ValueError as e:
            with self.status:  # where the request line went (in a kernel the Output widget captures it)
                print(f"Cannot generate: {e}"
                      + ("; the player below still shows the last rollout" if self.player else ""))

    def generate(self) -> list[Motion]:
        """Roll out the request the controls show and play it (the button's action)."""

        req = self.request()
        self.button.disabled = True
        self.status.clear_output()
        try:
            with self.status:
                print(f"{req.samples} sample(s) of {req.seconds:g} s from {req.clip} frames "
                      f"{req.seed_frame}..{req.seed_frame + req.prefix_frames - 1}, seed {req.seed}")
            self.truth, self.motions = make_rollouts(self.model, req, self.fps)
        finally:
            self.button.disabled = False
        motions = [self.truth, *self.motions]
        self.player = MotionPlayer(motions, labels=[m.name for m in motions],
                                   colors=[GROUND_TRUTH_COLOR] + [GENERATED_RED] * len(self.motions),
                                   given_frames=[None] + [req.prefix_frames] * len(self.motions),
                                   width=self.width, height=self.height)
        self.view.clear_output(wait=True)
        with self.view:
            display(self.player)
        return self.motions
