"""Running the experiments: every (row, seed) trained and evaluated in a pool of processes
(``run``: the family, the KL study, the VQ study), and the results files written and read
(``results/experiments{_quick}.{json,md}``, ``rollouts{_quick}.npz``, the studies' files)."""

from __future__ import annotations

import json
import multiprocessing
import platform
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

import lab

from ...data import corpus_manifest, load_corpus
from ...losses import LossConfig
from ...models.extrapolate import Extrapolator
from ...motion import Motion
from ...train import fit_statistics, prepare_clips, train
from ...utils import atomic_path, atomic_write, seed_everything
from .claims import STUDIES, check_claims
from .evaluate import evaluate, figure_values, summarize, test_set, test_windows
from .paper import PAPER, PAPER_SCALE
from .report import study_markdown, to_markdown
from .spec import (
    BASELINE_NAMES,
    MODEL_NAMES,
    PARTS,
    REGIME_NAMES,
    REGIMES,
    ExperimentConfig,
    build_model,
    display_name,
)

RESULTS_DIR = Path(__file__).resolve().parents[3] / "results"

_DATA: dict = {}  # per process: the training clips, the test set, its windows and the L1 scale


def prepared_data(cfg: ExperimentConfig) -> dict:
    """What training and evaluation at ``cfg``'s sizes read, built once per process:
    {"train": the training subjects' feature clips with mirrors, "test": ``test_set(cfg)``,
    "windows": its ``test_windows``, "scale": (135,) the L1 scale every row's -log P uses}."""
    key = (cfg.fps, cfg.clip_s, cfg.clips_per_category, cfg.long_clips, cfg.train.seq_len)
    if _DATA.get("key") != key:
        train_clips = prepare_clips(load_corpus("train", fps=cfg.fps), cfg.fps, mirror=True)
        test = test_set(cfg)
        # one L1 scale for every row's -log P: the one train() fits for seed 0 (each model trained
        # with its own seed's estimate, which differs from it by the noise of 512 windows)
        scale = fit_statistics(None, train_clips, replace(cfg.train, seed=0), normalization=False)
        _DATA.clear()
        _DATA.update(key=key, train=train_clips, test=test, windows=test_windows(test, cfg.train.seq_len), scale=scale)
    return _DATA


def _task(name: str, seed: int, cfg: ExperimentConfig, regime: str | None = None) -> tuple[str, int, dict, dict]:
    """Train (learned models) and evaluate one row for one seed, in this process; with a
    ``regime`` (a key of ``REGIMES``), model ``name`` trained with that KL term instead, and
    evaluated without the long rollouts."""

    torch.set_num_threads(cfg.threads)
    d = prepared_data(cfg)
    t0 = time.time()
    if name in BASELINE_NAMES:
        model, info, loss_config = Extrapolator(name), {"parameters": 0}, LossConfig(lambda_kl=1.0)
    else:
        seed_everything(seed)  # the initial weights: the same in any process, whatever ran before
        model, tc = build_model(name, cfg, seed)
        if regime is not None:
            kl_mode, lambda_kl, reduction = REGIMES[regime]
            tc = replace(tc, kl_mode=kl_mode, lambda_kl=lambda_kl, reduction=reduction)
        res = train(model, d["train"], tc, progress=False)
        hist = res.history
        loss_config = tc.loss_config()
        info = {"parameters": model.num_parameters(), "model_config": asdict(model.config),
                "train": {"seed": seed, "steps": tc.steps, "kl_mode": tc.kl_mode, "lambda_kl": tc.lambda_kl,
                          "lambda_vp": tc.lambda_vp, "reduction": tc.reduction,
                          "final_loss": float(np.mean(hist["loss"][-20:])),
                          "final_rec": float(np.mean(hist["rec"][-20:])), "final_kl": float(np.mean(hist["kl"][-20:]))}}
    t_train = round(time.time() - t0, 1)
    out, arrays = evaluate(model, d["test"], d["windows"], loss_config, d["scale"], cfg, seed, long=regime is None)
    out["timings_s"]["train"] = t_train
    out.update(info, cls=type(model).__name__)
    return name, seed, out, arrays


def versions() -> dict:
    """Python, torch, numpy, lab versions, the git commit (None outside a checkout) and the platform."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
    except Exception:  # not a git checkout
        commit = None

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
            "lab": lab.__version__, "git_commit": commit, "platform": platform.platform()}


def _run_tasks(tasks: list[tuple[str, str, int, str | None]], cfg: ExperimentConfig, progress: bool,
               desc: str) -> dict[str, dict[int, tuple[dict, dict]]]:
    """Run ``_task`` for every (key, model, seed, regime) of ``tasks``, ``cfg.workers`` at a
    time (in this process if 1); {key: {seed: (figures, arrays)}}."""
    done: dict[str, dict[int, tuple[dict, dict]]] = {}
    bar = tqdm(total=len(tasks), desc=desc, disable=not progress)
    if cfg.workers > 1:
        with ProcessPoolExecutor(cfg.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_task, n, s, cfg, r): k for k, n, s, r in tasks}
            for f in as_completed(futures):
                _, s, out, arrays = f.result()
                done.setdefault(futures[f], {})[s] = (out, arrays)
                bar.update(1)
    else:
        old = torch.get_num_threads()
        try:
            for k, n, s, r in tasks:
                done.setdefault(k, {})[s] = _task(n, s, cfg, r)[2:]
                bar.update(1)
        finally:
            torch.set_num_threads(old)
    bar.close()
    return done


def _row(per_seed: list[dict], description: str, kind: str, seeds: list[int]) -> dict:
    first = per_seed[0]
    row = {
        "description": description, "kind": kind, "class": first["cls"], "parameters": first["parameters"],
        "model_config": first.get("model_config"), "seeds": seeds,
        "train": [r["train"] for r in per_seed if "train" in r],
        "active_units": [r["table2"]["active_units"] for r in per_seed], "latent_dim": first["table2"]["latent_dim"],
        "values": figure_values(per_seed),
    }
    if first["long"] is not None:
        row["failed_long"] = [r["long"]["failed"] for r in per_seed]
    row["summary"] = summarize(row["values"])
    return row


def _header(cfg: ExperimentConfig, command: str | None, default: str) -> dict:
    return {"command": command or default + (" --quick" if cfg.name == "quick" else ""),
            "config": asdict(cfg), "versions": versions()}


def run(cfg: ExperimentConfig, out_dir: Path | str | None = RESULTS_DIR, progress: bool = True,
        command: str | None = None, parts: tuple[str, ...] = PARTS) -> dict:
    """Train and evaluate the rows of ``parts``: "family" (every model of ``cfg`` once per seed,
    the trivial rows once; ``experiments{_quick}.{json,md}``, ``rollouts{_quick}.npz``), "kl"
    (the KL regime study, ``KL_REGIMES``; ``kl_study{_quick}.{json,md}``) and "vq" (VQ-αRes
    under weaker KL terms, ``VQ_REGIMES``; ``vq_study{_quick}.{json,md}``). Writes to ``out_dir``
    (None: nothing) and returns {part: results dict}."""
    unknown = [p for p in parts if p not in PARTS]
    if unknown or not parts:
        raise ValueError(f"run: parts must be some of {PARTS}, got {parts}")
    out = {}
    suffix = "" if cfg.name == "full" else f"_{cfg.name}"
    if "family" in parts:
        out["family"] = _run_family(cfg, out_dir, progress, command, suffix)
    for part in ("kl", "vq"):
        if part in parts:
            out[part] = _run_study(part, cfg, out_dir, progress, command, suffix)
    return out


def _run_family(cfg: ExperimentConfig, out_dir, progress: bool, command: str | None, suffix: str) -> dict:
    t_all = time.time()
    tasks = [(n, n, s, None) for n in cfg.models for s in cfg.seeds] + [(b, b, 0, None) for b in cfg.baselines]
    done = _run_tasks(tasks, cfg, progress, "experiments: the family (model x seed)")
    test = prepared_data(cfg)["test"] if cfg.workers <= 1 else test_set(cfg)
    man = corpus_manifest()
    train_clips = [c for c in man["clips"] if c["split"] == "train"]
    results = _header(cfg, command, "python -m lab experiments") | {
        "paper_scale": PAPER_SCALE,
        "data": {"train": {"clips": len(train_clips), "minutes": round(sum(c["seconds"] for c in train_clips) / 60, 1),
                           "subjects": man["splits"]["train"], "mirrored": True},
                 "test": {"clips": test.clips, "categories": test.categories, "subjects": test.subjects,
                          "frames": int(test.feats.shape[1]), "long_clips": [test.clips[i] for i in test.long],
                          "sample_clip": test.clips[test.sample]}, "fps": cfg.fps},
        "paper": PAPER, "models": {}, "timings_s": {},
    }
    order = list(cfg.models) + list(cfg.baselines)
    for n in order:
        per_seed = [done[n][s][0] for s in sorted(done[n])]
        trivial = n in BASELINE_NAMES
        results["models"][n] = _row(per_seed, (MODEL_NAMES | BASELINE_NAMES)[n], "trivial" if trivial else "learned",
                                    [] if trivial else sorted(done[n]))
        results["timings_s"][n] = {k: round(sum(r["timings_s"][k] for r in per_seed), 1)
                                   for k in ("train", "eval", "long")}
    results["timings_s"]["total"] = round(time.time() - t_all, 1)
    results["claims"] = check_claims(results)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for n in order:
            s0 = done[n][min(done[n])][1]
            arrays[n] = s0["long"][: cfg.keep_clips]
            arrays[f"gen__{n}"] = s0["sample"]
        atomic_write(out / f"experiments{suffix}.json", json.dumps(results, indent=1, default=_json_default) + "\n")
        atomic_write(out / f"experiments{suffix}.md", to_markdown(results))
        with atomic_path(out / f"rollouts{suffix}.npz") as tmp:
            np.savez_compressed(tmp, fps=np.float32(cfg.fps),
                                clips=np.array([test.clips[i] for i in test.long][: cfg.keep_clips]),
                                sample_clip=np.array(test.clips[test.sample]),
                                real=test.feats[test.sample].numpy().astype(np.float32), **arrays)
    return results


def _run_study(part: str, cfg: ExperimentConfig, out_dir, progress: bool, command: str | None, suffix: str) -> dict:
    """One regime study of ``STUDIES``: its model trained in each of its regimes from every seed."""
    t_all = time.time()
    model, regimes, claims, stem, title = STUDIES[part]
    tasks = [(r, model, s, r) for r in regimes for s in cfg.seeds]
    done = _run_tasks(tasks, cfg, progress, f"experiments: {title.removeprefix('The ')} (regime x seed)")
    results = _header(cfg, command, f"python -m lab experiments --part {part}") | {
        "model": model, "regimes": {r: dict(zip(("kl_mode", "lambda_kl", "reduction"), v)) for r, v in regimes.items()},
        "models": {}, "timings_s": {}}
    if part != "kl":  # the stored KL study predates the field; a file without it is the KL study
        results["study"] = part
    for r in regimes:
        per_seed = [done[r][s][0] for s in sorted(done[r])]
        results["models"][r] = _row(per_seed, REGIME_NAMES[r], "learned", sorted(done[r]))
        results["timings_s"][r] = {k: round(sum(x["timings_s"][k] for x in per_seed), 1) for k in ("train", "eval")}
    results["timings_s"]["total"] = round(time.time() - t_all, 1)
    results["claims"] = check_claims(results, claims)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / f"{stem}{suffix}.json", json.dumps(results, indent=1, default=_json_default) + "\n")
        atomic_write(out / f"{stem}{suffix}.md", study_markdown(results))
    return results




def read_results(path: Path, run: str, keys: tuple[str, ...], what: str) -> dict:
    """A results JSON file (an object with ``keys``) as a dict; a clear error naming the file if
    it is missing (saying to run the command ``run`` that writes it), not JSON, or not ``what``."""
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `{run}` first")
    try:
        res = json.loads(path.read_text())
    except ValueError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    missing = [k for k in keys if k not in res] if isinstance(res, dict) else list(keys)
    if missing:
        raise ValueError(f"{path}: not {what} (missing {missing})")
    return res


def load_results(path: Path | str | None = None) -> dict:
    """The stored results (default ``results/experiments.json``) as a dict."""
    path = Path(path) if path is not None else RESULTS_DIR / "experiments.json"
    return read_results(path, "python -m lab experiments", ("command", "config", "models", "claims"),
                        "an experiments file")


def load_kl_study(path: Path | str | None = None) -> dict:
    """The stored KL regime study (default ``results/kl_study.json``) as a dict."""
    return load_study("kl", path)


def load_study(part: str, path: Path | str | None = None) -> dict:
    """The stored regime study ``part`` ("kl" or "vq"; default ``results/<its stem>.json``) as a dict."""
    stem = STUDIES[part].stem
    path = Path(path) if path is not None else RESULTS_DIR / f"{stem}.json"
    return read_results(path, f"python -m lab experiments --part {part}",
                        ("command", "config", "regimes", "models", "claims"),
                        f"a {STUDIES[part].title.removeprefix('The ')} file")


def load_rollouts(path: Path | str | None = None) -> dict:
    """The stored rollouts (default ``results/rollouts.npz``) as Motions.

    Returns {"fps", "clips": [the first ``keep_clips`` long rollouts' test clips], "long": {row: [Motion per clip]}
    (the first ``keep_s`` seconds of seed 0's long rollouts from each clip's first frame, in the
    world; frame 0 is real), "samples": {row: (S, T-1, 135) array} (seed 0's continuations of
    ``sample_clip`` from its first frame, canonical frame), "sample_clip", "real": (T, 135) that
    clip's real canonical features}.
    """
    path = Path(path) if path is not None else RESULTS_DIR / "rollouts.npz"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `python -m lab experiments` (or --quick) first")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k in ("fps", "clips", "sample_clip", "real"):
        if k not in arrays:
            raise ValueError(f"{path}: not a rollouts file (no {k!r} array)")
    fps, clips = float(arrays.pop("fps")), [str(c) for c in arrays.pop("clips")]
    out = {"fps": fps, "clips": clips, "sample_clip": str(arrays.pop("sample_clip")),
           "real": arrays.pop("real"), "long": {}, "samples": {}}
    for k, v in arrays.items():
        if k.startswith("gen__"):
            out["samples"][k[5:]] = v
        else:
            out["long"][k] = [Motion.from_features(torch.from_numpy(f), fps, name=f"{display_name(k)} · {c}")
                              for f, c in zip(v, clips)]
    return out


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


