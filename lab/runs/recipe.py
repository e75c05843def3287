"""A variant of the shipped C-model's recipe, trained and measured: the one evaluator behind
``python -m lab.pretrained.recipe_ablation`` (``lab/pretrained/ABLATION.md``) and
``benchmarks/recipe_variant.py``.

A variant is ``lab.pretrained.train_shipped``'s recipe (``MODEL_CONFIG``, ``TRAIN_CONFIG``) with
some fields replaced (``recipe_configs``). ``train_recipe`` trains it as ``train_shipped`` trains
the shipped model (initial weights from ``torch.manual_seed(SEED)``, the corpus's training
subjects, a pose prior for L_vp). ``measure`` measures a model, trained here or loaded from a
checkpoint, on windows and seed clips the caller chooses (``sampled_windows``,
``lab.eval.benchmark.one_step_windows``; ``corpus_seeds``, ``lab.eval.benchmark.benchmark_seeds``),
returning ``RecipeFigures``:

    one_step     ``lab.eval.benchmark.one_step_errors`` on the windows: the forecast from the past
                 only (``model.predict`` at eps = 0) beside copy-the-last-frame and constant
                 velocity, each {"e_rec", "joint_m"}
    ceiling      ``lab.eval.benchmark.decoder_ceiling`` on the same windows (None for a model
                 whose posterior does not see the next frame)
    rec          teacher-forced L_rec of that forecast, step units (``lab.losses.step_scale`` of
                 the windows), per sequence; lower is better
    kl_pose      the pose stream's raw KL, nats per sequence, on the same windows
    rollouts     one ``lab.eval.benchmark.RolloutResult`` per seed clip (the plausibility
                 verdict, speeds, the per-minute timeline): the first of ``samples``
                 continuations of ``minutes`` from the clip's first frame, noise seed k for the
                 k-th clip
    speed        median horizontal pelvis speed over every frame of every rollout, m/s
    diverge_3s   median over the seed clips of the mean distance between the first two samples'
                 heading-free poses 3 s after the seed frame, m (0: the samples never differ;
                 None with one sample)
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
import torch

from ..data import corpus_manifest, load_corpus
from ..eval.benchmark import (
    BenchmarkReference,
    RolloutResult,
    Seed,
    decoder_ceiling,
    evaluate_rollout,
    evenly,
    one_step_errors,
)
from ..eval.plausibility import heading_free_pose, pelvis_speed
from ..generate import rollout
from ..losses import step_scale, total_loss
from ..losses.kl import kl_normal
from ..models import ModelOutput, TwoStreamVRNN, VRNNConfig
from ..motion.gravity import GRAVITY, Gravity
from ..pretrained.train_shipped import FPS, MODEL_CONFIG, SEED, TRAIN_CONFIG
from ..train import TrainConfig, TrainResult, prepare_clips, sample_batch, train, train_config_from_dict

DIVERGE_AT_S = 3.0  # seconds after the seed frame at which two samples' poses are compared

__all__ = ["RecipeFigures", "recipe_configs", "train_recipe", "sampled_windows", "corpus_seeds", "teacher_forced",
           "measure", "failed_measures", "DIVERGE_AT_S"]


def recipe_configs(model_fields: dict, train_fields: dict) -> tuple[VRNNConfig, TrainConfig]:
    """(VRNNConfig, TrainConfig) of the shipped recipe with ``model_fields`` / ``train_fields``
    replaced (a TypeError names an unknown field, a ValueError a bad value)."""
    return dataclasses.replace(MODEL_CONFIG, **model_fields), dataclasses.replace(TRAIN_CONFIG, **train_fields)


def train_recipe(model_config: VRNNConfig, train_config: TrainConfig, clips: list | None = None, pose_prior=None,
                 progress: bool = False) -> tuple[TwoStreamVRNN, TrainResult, float]:
    """(model, TrainResult, training seconds): a ``TwoStreamVRNN(model_config)`` from the shipped
    recipe's initial weights (``torch.manual_seed(SEED)``; ``train_config.seed`` draws the batches
    and noise) trained on ``clips`` (default: the corpus's training subjects) with ``pose_prior``
    for L_vp."""
    clips = load_corpus("train", fps=FPS) if clips is None else clips
    torch.manual_seed(SEED)
    model = TwoStreamVRNN(model_config)
    t = time.perf_counter()
    result = train(model, clips, train_config, pose_prior=pose_prior, progress=progress)
    return model, result, time.perf_counter() - t


def sampled_windows(split: str, n: int = 256, seq_len: int = TRAIN_CONFIG.seq_len,
                    subjects: list[int] | None = None) -> torch.Tensor:
    """(n, seq_len, 135) windows drawn at random (generator seeded with ``SEED``, rotated about Z
    as the shipped recipe trains) from the canonical clips of the corpus's ``split``, prepared as
    the shipped recipe prepares its training clips (floor height, no mirror images).
    ``subjects``: only these subjects' clips (the subjects a stored table was measured on)."""
    clips = load_corpus(split, fps=FPS)
    if subjects is not None:
        subject = {c["clip"]: c["subject"] for c in corpus_manifest()["clips"]}
        clips = [m for m in clips if subject[m.name] in set(subjects)]
        if not clips:
            raise ValueError(f"sampled_windows: the corpus's {split} split holds no clip of subjects {subjects}")
    clips = prepare_clips(clips, FPS, mirror=False, floor_height=MODEL_CONFIG.floor_height)
    return sample_batch(clips, n, seq_len, torch.Generator().manual_seed(SEED), MODEL_CONFIG.rotate_z)


def corpus_seeds(split: str, n: int) -> list[Seed]:
    """``n`` evenly spaced clips of the corpus's ``split`` (``lab.eval.benchmark.evenly``), as
    benchmark seeds (their categories from the corpus manifest)."""
    category = {c["clip"]: c["category"] for c in corpus_manifest()["clips"]}
    return [Seed(m.name, f"cmu {split}", category[m.name], m) for m in evenly(load_corpus(split, fps=FPS), n)]


@torch.no_grad()
def teacher_forced(model, windows: torch.Tensor, train_config: TrainConfig, scale: torch.Tensor) -> tuple[float, float]:
    """(L_rec per sequence in step units of the one-step prediction from the past only,
    ``model.predict`` at eps = 0, with ``train_config``'s loss; the pose stream's raw KL in nats
    per sequence) on (N, T, 135) ``windows``; ``scale`` (135,) the step units."""
    eps = torch.zeros(windows.shape[0], windows.shape[1] - 1, model.noise_dim)
    out = model(windows, eps=eps)
    pred = ModelOutput(model.predict(windows, eps=eps))
    parts = total_loss(pred, windows[:, 1:], train_config.loss_config(), None, scale=scale)
    mu, lv = out.posteriors[1]
    return float(parts["rec"]), float(kl_normal(mu, lv).sum((1, 2)).mean())


@dataclass
class RecipeFigures:
    """What ``measure`` finds (definitions in the module docstring)."""

    one_step: dict[str, dict[str, float]]
    ceiling: dict[str, float] | None
    rec: float | None  # None for a model without the two streams' posteriors
    kl_pose: float | None
    rollouts: list[RolloutResult]
    speed: float
    diverge_3s: float | None

    @property
    def plausible(self) -> float:
        """The fraction of the rollouts that pass every plausibility measure that applies."""
        return sum(r.plausible for r in self.rollouts) / len(self.rollouts)

    def failing(self, n: int = 3) -> list[tuple[str, int]]:
        """The ``n`` measures that fail most often, with the number of rollouts each fails."""
        return Counter(name for r in self.rollouts for name in failed_measures(r)).most_common(n)


def failed_measures(result: RolloutResult) -> list[str]:
    """The plausibility measures that apply to a rollout and fail, in ``assess``'s order."""
    return [name for name, (_, applies, passed) in result.measures.items() if applies and not passed]


def measure(model, windows: torch.Tensor, seeds: list[Seed], minutes: float, reference: BenchmarkReference,
            gravity: Gravity | None = GRAVITY, samples: int = 1) -> RecipeFigures:
    """``RecipeFigures`` of ``model`` (its loss from its own training config,
    ``model.checkpoint_info``) on ``windows`` (N, T, 135) and ``minutes`` of rollout from each
    of ``seeds``, judged against ``reference``. ``gravity``: as ``lab.generate.rollout`` applies
    it (None: the model's raw output); ``samples``: continuations per seed (2 or more for
    ``diverge_3s``)."""
    model.eval()
    one_step = one_step_errors(model, windows)
    ceiling = decoder_ceiling(model, windows)
    rec = kl_pose = None
    if isinstance(model, TwoStreamVRNN):
        rec, kl_pose = teacher_forced(model, windows, train_config_from_dict(model.checkpoint_info["train_config"]),
                                      step_scale(windows))
    n_frames = int(round(minutes * 60 * FPS))
    results, speeds, gaps = [], [], []
    for k, s in enumerate(seeds):
        motions = rollout(model, s.motion[:1], n_frames, n_samples=samples, seed=k, gravity=gravity)
        results.append(evaluate_rollout(motions[0], s.category, reference))
        speeds.append(pelvis_speed(motions[0]))
        if samples >= 2:
            a, b = motions[:2]
            i = int(DIVERGE_AT_S * a.fps)
            gap = heading_free_pose(a[i:i + 1]) - heading_free_pose(b[i:i + 1])
            gaps.append(float(np.linalg.norm(gap, axis=-1).mean()))
    return RecipeFigures(one_step, ceiling, rec, kl_pose, results, float(np.median(np.concatenate(speeds))),
                         float(np.median(gaps)) if gaps else None)
