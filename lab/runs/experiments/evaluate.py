"""Every figure of one trained model (or trivial predictor) on the test subjects' clips: Table 2
teacher-forced (``evaluate_representation``), Tables 3-4 from the three prefixes
(``evaluate_generation``), the long rollouts judged for plausibility (``evaluate_long``); then
each figure as a (seeds x clips) matrix (``figure_values``) with its interval (``summarize``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import torch

from ... import intervals as I
from ...data import corpus_manifest, load_corpus, load_split
from ...eval import metrics as M
from ...eval.benchmark import evenly
from ...eval.metrics import prefix_frames
from ...eval.plausibility import assess
from ...generate import rollout_features, to_world
from ...losses import LossConfig, kl_term, total_loss
from ...losses.kl import active_units, charbonnier_grad, kl_normal
from ...models.extrapolate import Extrapolator
from ...motion import Motion
from ...motion.canonical import canonicalize
from .paper import PREFIXES
from .spec import ExperimentConfig

SAMPLE_CATEGORY = "dance"  # the continuations of the first test clip of this activity are stored


def test_features(fps: float = 30.0) -> list[tuple[str, torch.Tensor]]:
    """[(name, (T, 135) canonical features)] of the lab's three DeepMimic test samples, each
    canonicalised at its first frame (the worked examples of notebook 07 and the ablations)."""

    out = []
    for m in load_split("test", fps=fps):
        c, _ = canonicalize(m.to(torch.float32))
        out.append((m.name, c.to_features().float()))
    return out


@dataclass
class TestSet:
    """The evaluation clips. feats (C, N, 135) canonical features of each clip's first N frames
    (its canonical frame at frame 0); clips, categories, subjects (C,); long (K,) indices of the
    clips the long rollouts start from; seeds [Motion] the first frame of each clip in the world
    (for ``lab.generate.to_world``); frames [CanonicalFrame]."""

    feats: torch.Tensor
    clips: list[str]
    categories: list[str]
    subjects: list[int]
    long: list[int]
    seeds: list[Motion]
    frames: list
    fps: float

    @property
    def sample(self) -> int:
        """The clip whose continuations are stored: the first of ``SAMPLE_CATEGORY`` (else the first)."""
        return next((i for i, c in enumerate(self.categories) if c == SAMPLE_CATEGORY), 0)


def test_set(cfg: ExperimentConfig) -> TestSet:
    """The test subjects' clips of at least ``clip_s`` seconds, cropped to it, at most
    ``clips_per_category`` per activity (evenly spaced in the corpus's order), activities in
    alphabetical order; ``long_clips`` of them (the first of each activity, then the second,
    ...) seed the long rollouts."""
    info = {c["clip"]: c for c in corpus_manifest()["clips"]}
    n = int(round(cfg.clip_s * cfg.fps))
    by_cat: dict[str, list[Motion]] = {}
    for m in load_corpus("test", fps=cfg.fps):
        if len(m) >= n:
            by_cat.setdefault(info[m.name]["category"], []).append(m)
    if not by_cat:
        raise ValueError(f"test_set: no test clip has {n} frames (clip_s = {cfg.clip_s} s)")
    chosen = [m for cat in sorted(by_cat) for m in evenly(by_cat[cat], cfg.clips_per_category)]
    feats, frames, seeds = [], [], []
    for m in chosen:
        m = m[:n].to(torch.float32)
        canon, frame = canonicalize(m)
        feats.append(canon.to_features().float())
        frames.append(frame)
        seeds.append(m[:1])
    cats = [info[m.name]["category"] for m in chosen]
    rank = [sum(c == cats[i] for c in cats[:i]) for i in range(len(cats))]  # 0 for each activity's first clip
    long = sorted(range(len(chosen)), key=lambda i: (rank[i], i))[: cfg.long_clips]
    return TestSet(torch.stack(feats), [m.name for m in chosen], cats, [int(info[m.name]["subject"]) for m in chosen],
                   sorted(long), seeds, frames, cfg.fps)


def test_windows(test: TestSet, seq_len: int) -> torch.Tensor:
    """(C, W, seq_len, 135): each test clip's canonical features cut into W non-overlapping
    windows, as ``lab.train.sample_batch`` cuts its training windows from canonical clips."""
    N = test.feats.shape[1]
    return torch.stack([test.feats[:, a:a + seq_len] for a in range(0, N - seq_len + 1, seq_len)], 1)


# ---------------------------------------------------------------------------- evaluation
def _generate(model, prefix: torch.Tensor, n: int, g: torch.Generator) -> torch.Tensor:
    if isinstance(model, Extrapolator):
        return model.continue_features(prefix, n)
    return rollout_features(model, prefix, n, g, path="auto")


def _joints(feats: torch.Tensor, fps: float) -> np.ndarray:
    """(T, 135) features -> (T, 22, 3) joint positions (metres)."""
    return Motion.from_features(feats.float(), fps).joint_positions().numpy()


@torch.no_grad()
def evaluate_representation(model, windows: torch.Tensor, loss_config: LossConfig, rec_scale: torch.Tensor,
                            n_draws: int, g: torch.Generator) -> dict:
    """Table 2 per clip from (C, W, L, 135) ``windows``: {"e_rec", "e_trec", "neg_log_p", "kl"}
    each (C,) (means over the clip's windows and ``n_draws`` posterior draws), and
    "active_units", "latent_dim" over all windows (None for a deterministic model).

    neg_log_p: the training loss without L_vp (``lab.losses.total_loss`` with ``loss_config``,
    whose KL term is the model's own), nats per window; kl: the plain KL of the posterior to
    N(0, I) (to S's prior), nats per window; psi_grad_sequence, psi_grad_element: Ψ'(s) where
    s is what Eq. 7 applies Ψ to (each window's KL summed over time and dimensions, per
    stream) or what the per-element variant does (the KL averaged over the clip's windows,
    time and dimensions, per stream), averaged over the streams: how much of the KL's gradient
    Ψ passes on (1: Ψ and the KL train alike)."""
    model.eval()
    cfg = replace(loss_config, lambda_vp=0.0)
    nd = model.noise_dim
    rows = {k: [] for k in ("e_rec", "e_trec", "neg_log_p", "kl", "psi_grad_sequence", "psi_grad_element")}
    mus = []
    for x in windows:
        acc = {k: [] for k in rows}
        for _ in range(n_draws if nd else 1):
            eps = torch.randn(x.shape[0], x.shape[1] - 1, nd, generator=g) if nd else None
            out = model(x, eps=eps)
            target = x[:, 1:]
            acc["e_rec"].append(M.e_rec(out.pred, target))
            acc["e_trec"].append(M.e_trec(out.pred, target))
            acc["neg_log_p"].append(float(total_loss(out, target, cfg, None, rec_scale)["loss"]))
            acc["kl"].append(float(kl_term(out.posteriors, "standard")))  # 0 without posteriors
            kls = [kl_normal(mu, lv) for mu, lv in out.posteriors]  # per stream (W, T-1, D)
            acc["psi_grad_sequence"].append(
                float(np.mean([charbonnier_grad(k.sum((1, 2))).mean() for k in kls])) if kls else 0.0)
            acc["psi_grad_element"].append(float(np.mean([charbonnier_grad(k.mean()) for k in kls])) if kls else 0.0)
        for k in rows:
            rows[k].append(float(np.mean(acc[k])))
        if out.posteriors:
            mus.append(torch.cat([mu for mu, _ in out.posteriors], -1).flatten(0, 1))
    res = {k: v for k, v in rows.items()}
    if mus:
        mu = torch.cat(mus, 0)
        res["active_units"], res["latent_dim"] = active_units(mu), int(mu.shape[-1])
    else:
        res["active_units"] = res["latent_dim"] = None
    return res


@torch.no_grad()
def evaluate_generation(model, test: TestSet, n_samples: int, g: torch.Generator,
                        prefixes: tuple[str, ...] = PREFIXES) -> tuple[dict, np.ndarray | None]:
    """Tables 3 and 4 per clip: {prefix: {"pser", "pskld", "pskld_reverse", "diversity",
    "apd_m"} each (C,) (NaN where a continuation is not finite)}, and the (S, N-1, 135) 1-frame
    continuations of the sample clip."""
    C, N, _ = test.feats.shape
    res, sample = {}, None
    for pre in prefixes:
        P = prefix_frames(N, pre)
        prefix = test.feats[:, :P].repeat_interleave(n_samples, 0)  # (C*S, P, 135), each clip's samples together
        gen = _generate(model, prefix, N - P, g).float().reshape(C, n_samples, N - P, -1)
        if pre == "1-frame":
            sample = gen[test.sample].numpy().astype(np.float32)
        rows = {k: [] for k in ("pser", "pskld", "pskld_reverse", "diversity", "apd_m")}
        for c in range(C):
            if not torch.isfinite(gen[c]).all():
                for k in rows:
                    rows[k].append(float("nan"))
                continue
            real = test.feats[c, P:]
            f = [M.frequency_metrics(s, real) for s in gen[c]]
            for k in ("pser", "pskld", "pskld_reverse"):
                rows[k].append(float(np.mean([fi[k] for fi in f])))
            rows["diversity"].append(M.diversity(gen[c]))
            rows["apd_m"].append(M.apd(np.stack([_joints(s, test.fps).reshape(len(s), -1) for s in gen[c]])))
        res[pre] = rows
    return res, sample


@torch.no_grad()
def evaluate_long(model, test: TestSet, seconds: float, keep_s: float, g: torch.Generator) -> tuple[dict, np.ndarray]:
    """``seconds`` of motion from the first frame of each of the ``test.long`` clips, in the
    world, judged by ``lab.eval.plausibility.assess``. Returns ({"clips", "plausible" (K,) 0/1,
    "failed" [[measure names]], "measures" {name: (K,) values}, "passed" {name: (K,) 0/1}},
    (K, keep, 135) float32 world-frame features of the first ``keep_s`` seconds)."""

    n = int(round(seconds * test.fps))
    first = test.feats[test.long, :1]  # (K, 1, 135)
    gen = _generate(model, first, n, g).float()
    res = {"clips": [test.clips[i] for i in test.long], "plausible": [], "failed": [], "measures": {}, "passed": {}}
    keep = min(int(round(keep_s * test.fps)), n + 1)
    excerpt = []
    for k, i in enumerate(test.long):
        feats = torch.cat([first[k], gen[k]], 0)
        m = to_world(feats, test.seeds[i], test.frames[i], 0.0, name=f"{test.clips[i]} rollout")
        excerpt.append(m.to_features()[:keep].numpy().astype(np.float32))
        if not torch.isfinite(feats).all():
            res["plausible"].append(0.0)
            res["failed"].append(["finite"])
            continue
        v = assess(m)
        res["plausible"].append(float(v.ok))
        res["failed"].append(v.failed())
        for name, meas in v.measures.items():
            if meas.applies:
                res["measures"].setdefault(name, {})[k] = float(meas.value)
                res["passed"].setdefault(name, {})[k] = float(meas.passed)
    K = len(test.long)
    for part in ("measures", "passed"):  # every rollout's entry, NaN where a measure did not apply
        res[part] = {name: [d.get(k, float("nan")) for k in range(K)] for name, d in res[part].items()}
    return res, np.stack(excerpt)


def evaluate(model, test: TestSet, windows: torch.Tensor, loss_config: LossConfig, rec_scale: torch.Tensor,
             cfg: ExperimentConfig, seed: int, long: bool = True) -> tuple[dict, dict]:
    """Every figure of one trained model (or trivial predictor) from one training seed:
    ({"table2", "table3_4", "long", "timings_s"}, {"long": excerpt, "sample": continuations});
    without ``long`` the long rollouts are skipped ("long" None)."""
    g = torch.Generator().manual_seed(cfg.eval_seed * 1_000_003 + seed)
    t0 = time.time()
    rep = evaluate_representation(model, windows, loss_config, rec_scale, cfg.n_draws, g)
    gen, sample = evaluate_generation(model, test, cfg.n_samples, g)
    t1 = time.time()
    long, excerpt = evaluate_long(model, test, cfg.long_s, cfg.keep_s, g) if long else (None, None)
    timings = {"eval": round(t1 - t0, 1), "long": round(time.time() - t1, 1)}
    return ({"table2": rep, "table3_4": gen, "long": long, "timings_s": timings},
            {"long": excerpt, "sample": sample})



def figure_values(per_seed: list[dict]) -> dict[str, list[list[float]]]:
    """Every figure of a row as a (seeds, clips) matrix (lists, for JSON): Table 2's per clip,
    Tables 3-4's per prefix and averaged over the prefixes, active units as a fraction (one
    column), the long rollouts' plausibility per rollout."""
    v: dict[str, list] = {}

    def put(key, row):
        v.setdefault(key, []).append([float(x) for x in row])

    for r in per_seed:
        t2 = r["table2"]
        for k in ("e_rec", "e_trec", "neg_log_p", "kl", "psi_grad_sequence", "psi_grad_element"):
            put(k, t2[k])
        if t2["latent_dim"]:
            put("active_fraction", [t2["active_units"] / t2["latent_dim"]])
        g = r["table3_4"]
        for p in PREFIXES:
            for k in ("pser", "pskld", "pskld_reverse", "diversity", "apd_m"):
                put(f"{k}@{p}", g[p][k])
        put("abs_pser", np.mean([np.abs(g[p]["pser"]) for p in PREFIXES], 0))
        for k in ("pskld", "diversity", "apd_m"):
            put(k, np.mean([g[p][k] for p in PREFIXES], 0))
        lg = r["long"]
        if lg is None:
            continue
        put("plausible", lg["plausible"])
        for name, vals in lg["measures"].items():
            put(f"long:{name}", vals)
        for name, vals in lg["passed"].items():
            put(f"pass:{name}", vals)
    return v


def summarize(values: dict[str, list[list[float]]]) -> dict[str, dict | None]:
    """{figure: ``lab.intervals.estimate`` of its matrix}, None where an entry is NaN (a
    diverged continuation, a measure that did not apply)."""
    out = {}
    for k, m in values.items():
        a = np.asarray(m, dtype=np.float64)
        out[k] = I.estimate(a) if a.size and np.isfinite(a).all() else None
    return out

