"""The paper's claims, each judged from the interval of a difference: reproduced, contradicted or
undecided (``check_claims``). ``CLAIMS`` for the family (Tables 2-4, Sec. 3.3, and two beyond the
paper), ``KL_CLAIMS`` and ``VQ_CLAIMS`` for the regime studies (``STUDIES``)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ... import intervals as I
from .spec import KL_REGIMES, KL_STUDY_MODEL, REGIME_NAMES, VQ_REGIMES, VQ_STUDY_MODEL, display_name

_C = ("C-aRes-GRU", "C-aRes-LSTM")
_B = ("VQ-aRes", "S")
_CB = tuple((c, b) for c in _C for b in _B)
_PSI = (("C-aRes-GRU", "C-aRes-GRU-stdKL"),)

# (key, claim, where, figure, "lower"/"higher" (A than B), pairs (A, B))
CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("alpha_residual", "the α-residual lowers e_rec", "Tab. 2", "e_rec", "lower",
     (("C-aRes-LSTM", "C-LSTM"), ("VQ-aRes", "VQ"))),
    ("pser", "C-models have PSER nearer 0 than VQ-αRes and S (|PSER| over the 3 prefixes)", "Tab. 3",
     "abs_pser", "lower", _CB),
    ("pskld", "C-models have a lower PSKLD than VQ-αRes and S (over the 3 prefixes)", "Tab. 3",
     "pskld", "lower", _CB),
    ("diversity", "C-models are more diverse than VQ-αRes and S (std over the 3 prefixes)", "Tab. 4",
     "diversity", "higher", _CB),
    ("active_units", "Ψ(KL) keeps more latent units active than the standard KL", "Sec. 3.3, Prop. 1 (3)",
     "active_fraction", "higher", _PSI),
    ("elbo", "Ψ(KL) gives a higher ELBO (a lower −log P) than the standard KL", "Prop. 1 (1)",
     "neg_log_p", "lower", _PSI),
    ("plausible", "C-models' ten-minute rollouts pass every plausibility measure more often than VQ-αRes's and S's",
     "beyond the paper (its 'perpetual motion')", "plausible", "higher", _CB),
    ("beats_trivial_e_rec", "the C-model predicts the next frame better than constant velocity and the line (e_rec)",
     "beyond the paper", "e_rec", "lower", (("C-aRes-GRU", "constant-velocity"), ("C-aRes-GRU", "linear"))),
    ("beats_trivial_pser", "the C-model's motion frequency is nearer the real one than the trivial rows' (|PSER|)",
     "beyond the paper", "abs_pser", "lower", (("C-aRes-GRU", "linear"), ("C-aRes-GRU", "zero-velocity"))),
)

_KL_PAIRS = tuple((f"psi-{g}", f"kl-{g}") for g in ("seq-1", "seq-100", "seq-1000", "elem-1"))
KL_CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("active_units", "Ψ(KL) keeps more latent units active than the KL", "Prop. 1 (3)",
     "active_fraction", "higher", _KL_PAIRS),
    ("elbo", "Ψ(KL) gives a higher ELBO (a lower −log P) than the KL", "Prop. 1 (1)", "neg_log_p", "lower", _KL_PAIRS),
    ("posterior", "Ψ(KL) keeps more information in the posterior (a larger KL) than the KL", "Sec. 3.3",
     "kl", "higher", _KL_PAIRS),
    ("diversity", "Ψ(KL) gives more diverse samples than the KL", "Tab. 4's reason", "diversity", "higher", _KL_PAIRS),
)
_VQ_PAIRS = tuple((r, "psi-seq-1") for r in VQ_REGIMES if r != "psi-seq-1")  # each weaker KL vs the paper's recipe
VQ_CLAIMS: tuple[tuple[str, str, str, str, str, tuple], ...] = (
    ("active_units", "a weaker KL term keeps more of VQ-αRes's latent units active than the paper's recipe",
     "A.1 (VQ as strong as the paper's)", "active_fraction", "higher", _VQ_PAIRS),
    ("posterior", "a weaker KL term keeps more information in VQ-αRes's posterior (a larger KL)", "Sec. 3.3",
     "kl", "higher", _VQ_PAIRS),
    ("diversity", "a weaker KL term makes VQ-αRes's samples more diverse", "Tab. 4", "diversity", "higher", _VQ_PAIRS),
    ("e_rec", "a weaker KL term lowers VQ-αRes's e_rec", "Tab. 2", "e_rec", "lower", _VQ_PAIRS),
)


class Study(NamedTuple):
    """A regime study ``run`` knows: one model trained under each of several KL terms."""

    model: str  # a key of MODELS
    regimes: dict  # {regime: (kl_mode, lambda_kl, reduction)}, keys of REGIMES
    claims: tuple  # judged regime against regime (check_claims)
    stem: str  # the results files' name: results/<stem>{_quick}.{json,md}
    title: str


STUDIES: dict[str, Study] = {
    "kl": Study(KL_STUDY_MODEL, KL_REGIMES, KL_CLAIMS, "kl_study", "The KL regime study"),
    "vq": Study(VQ_STUDY_MODEL, VQ_REGIMES, VQ_CLAIMS, "vq_study", "The VQ collapse study"),
}


def claims_against_study(results: dict, study: dict, regime: str, row: str = "VQ-aRes",
                         keys: tuple[str, ...] = ("pser", "pskld", "diversity")) -> list[dict]:
    """The family's claims ``keys`` with ``row`` replaced by the study's ``regime`` (trained on the
    same data, scored on the same clips), judged on the pairs that involve ``row``: the C-models
    against a VQ-αRes whose posterior did not collapse."""
    models = dict(results["models"]) | {row: study["models"][regime]}
    name = f"{display_name(row)} ({REGIME_NAMES[regime]})"

    def rename(claim: str) -> str:  # the pairs without S are judged, so "VQ-αRes and S" becomes the study's row
        both = f"{display_name(row)} and S"
        return claim.replace(both, name) if both in claim else claim.replace(display_name(row), name)

    sel = tuple((k, rename(claim), where, figure, better, tuple(p for p in pairs if row in p))
                for k, claim, where, figure, better, pairs in CLAIMS if k in keys)
    return check_claims({"models": models}, sel)


def _matrix(results: dict, name: str, figure: str) -> np.ndarray | None:
    m = (results["models"].get(name) or {}).get("values", {}).get(figure)
    if m is None:
        return None
    a = np.asarray(m, dtype=np.float64)
    return a if a.size and np.isfinite(a).all() else None


def check_claims(results: dict, claims: tuple = CLAIMS) -> list[dict]:
    """Each of ``claims`` (default ``CLAIMS``; ``KL_CLAIMS``, ``VQ_CLAIMS`` for the studies) judged
    from the intervals: {"key", "claim", "where", "figure", "verdict",
    "pairs": [{"a", "b", "a_mean", "b_mean", "diff": Estimate, "verdict"}]}.

    A pair's verdict comes from the 95 % interval of A - B (``lab.intervals.verdict``); the
    claim's is that verdict if every pair agrees, "mixed" if they do not, and "not tested" where
    a row was not run or has a NaN figure (diverged, or a measure that did not apply)."""
    out = []
    for key, claim, where, figure, better, pairs in claims:
        rows = []
        for a, b in pairs:
            ma, mb = _matrix(results, a, figure), _matrix(results, b, figure)
            if ma is None or mb is None or ma.shape[1] != mb.shape[1]:
                rows.append({"a": a, "b": b, "verdict": "not tested"})
                continue
            d = I.difference(ma, mb)
            rows.append({"a": a, "b": b, "a_mean": float(ma.mean()), "b_mean": float(mb.mean()), "diff": d,
                         "verdict": I.verdict(d, better)})
        vs = {r["verdict"] for r in rows}
        verdict = "not tested" if "not tested" in vs else (vs.pop() if len(vs) == 1 else "mixed")
        out.append({"key": key, "claim": claim, "where": where, "figure": figure, "better": better,
                    "verdict": verdict, "pairs": rows})
    return out

