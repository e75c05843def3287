"""Checked exercises: ``lab.exercises.check("07.1", answer)`` says right or wrong, and why.

Each exercise of the notebooks has an id ``"NN.k"`` (notebook NN, e.g. ``"02b"``, exercise k), the kind of
``answer`` it expects (``EXERCISES[id].expects``) and a checker that tests an answer without
printing the solution: a function is tried on inputs of the checker's own, a number is compared
within a tolerance, a choice among lettered options is told which misconception it shows.

In the full (instructor) edition the solution cells call ``check`` with the solution, so nbval
keeps every checker in step with its notebook; the student edition (``lab.student``) drops the
solutions and puts a check cell after each exercise, with ``answer = ...`` for the student to fill.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import torch

from .apps.rollout_app import RolloutRequest, make_rollouts
from .data import load_corpus, load_sample
from .data.corpus import corpus_manifest, minutes_by
from .eval import metrics as M
from .eval.benchmark import benchmark_reference, divergence_time
from .eval.plausibility import assess
from .eval.rollout_stats import angular_speed, reference_stats
from .generate import rollout
from .geometry import rotations as rot
from .losses.kl import charbonnier_grad
from .models import load_pretrained
from .motion.canonical import canonicalize
from .runs import experiments as E

__all__ = ["EXERCISES", "Exercise", "Result", "check"]


@dataclass(frozen=True)
class Result:
    exercise: str
    ok: bool | None  # None: no answer yet
    message: str

    def __str__(self) -> str:
        mark = {True: "right", False: "not yet", None: "no answer yet"}[self.ok]
        return f"Exercise {self.exercise}: {mark}. {self.message}"

    def _repr_markdown_(self) -> str:
        mark = {True: "✅ right", False: "❌ not yet", None: "✏️ no answer yet"}[self.ok]
        return f"**Exercise {self.exercise}: {mark}.** {self.message}"

    def __bool__(self) -> bool:
        return bool(self.ok)


class _Wrong(Exception):
    """Raised by a checker: the answer is wrong, for the reason given."""


@dataclass(frozen=True)
class Exercise:
    id: str
    expects: str  # what to assign to `answer`, shown in the student's check cell
    checker: Callable[[Any], str] = field(repr=False)  # returns the "why it is right" text or raises _Wrong


EXERCISES: dict[str, Exercise] = {}


def _exercise(ex_id: str, expects: str):
    def register(fn):
        if ex_id in EXERCISES:
            raise ValueError(f"exercise {ex_id} registered twice")
        EXERCISES[ex_id] = Exercise(ex_id, expects, fn)
        return fn
    return register


def check(ex_id: str, answer: Any = ...) -> Result:
    """Check ``answer`` for exercise ``ex_id``; ``...`` (the student edition's placeholder) is "no answer yet"."""
    if ex_id not in EXERCISES:
        raise KeyError(f"no exercise {ex_id!r} in lab.exercises (known: {', '.join(sorted(EXERCISES))})")
    ex = EXERCISES[ex_id]
    if answer is ... or answer is None:
        return Result(ex_id, None, f"Set `answer` to {ex.expects}, then run this cell again.")
    try:
        why = ex.checker(answer)
    except _Wrong as e:
        return Result(ex_id, False, str(e))
    except Exception as e:  # the student's function raised: say so, do not crash the notebook
        return Result(ex_id, False, f"evaluating your answer raised {type(e).__name__}: {e}")
    return Result(ex_id, True, why)


# --- helpers -----------------------------------------------------------------------------------


def _tensor(x, name="your answer"):
    try:
        return torch.as_tensor(x, dtype=torch.float64)
    except Exception as e:
        raise _Wrong(f"{name} should be numbers (a tensor, array or list), got {type(x).__name__}") from e


def _number(x) -> float:
    try:
        return float(x)
    except Exception as e:
        raise _Wrong(f"expected one number, got {type(x).__name__}") from e


def _callable(x, what: str):
    if not callable(x):
        raise _Wrong(f"expected a function ({what}), got {type(x).__name__}")
    return x


def _close_number(answer, truth: float, tol: float, why: str, hint_low: str, hint_high: str) -> str:
    a = _number(answer)
    if math.isnan(a):
        raise _Wrong("your answer is NaN")
    if abs(a - truth) <= tol:
        return why
    raise _Wrong(hint_low if a < truth else hint_high)


def _choice(answer, right: str, reasons: dict[str, str], why: str) -> str:
    a = str(answer).strip().lower().strip("()")
    if a == right:
        return why
    if a in reasons:
        raise _Wrong(reasons[a])
    raise _Wrong(f"answer with one letter: {', '.join(repr(k) for k in sorted([*reasons, right]))}")


def _random_rotations(n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    return rot.axis_angle_to_matrix(torch.randn(n, 3, generator=g, dtype=torch.float64))


def _spd(n: int, g):
    a = torch.randn(n, n, generator=g, dtype=torch.float64)
    return a @ a.T + n * torch.eye(n, dtype=torch.float64)


# --- 00 start here -------------------------------------------------------------------------------


@_exercise("00.1", "the number of frames (an integer) in ten minutes of motion at the lab's 30 fps")
def _ex00_1(answer):
    a = _number(answer)
    if a == 10 * 60 * 30:
        return ("18 000 frames: 10 min x 60 s x 30 frames/s. The paper's \"72000 frames (10 minutes)\" count "
                "its 120 Hz; the lab runs at 30 fps, a quarter of the steps for the same motion.")
    if a == 10 * 60 * 120:
        raise _Wrong("that is ten minutes at the paper's 120 Hz; the lab's motion is at 30 fps")
    if a == 10 * 60:
        raise _Wrong("that is the number of seconds; each second has 30 frames")
    raise _Wrong("frames = minutes x 60 s/min x frames per second")


# --- 01 rotations --------------------------------------------------------------------------------


@_exercise("01.1", "a function `answer(phi)` that returns the 6D code of R_z(phi) "
                   "(6 numbers) for an angle phi in radians")
def _ex01_1(answer):
    f = _callable(answer, "phi -> 6 numbers")
    for phi in (0.0, math.radians(30), 1.0, -2.5, 3.0):
        got = _tensor(f(phi)).reshape(-1)
        if got.numel() != 6:
            raise _Wrong(f"a 6D code has 6 numbers; yours has {got.numel()}")
        R = rot.rotation_about_z(torch.tensor(phi)).to(torch.float64)
        if torch.allclose(got, rot.matrix_to_rot6d(R), atol=1e-6):
            continue
        if torch.allclose(got, torch.cat([R[0], R[1]]), atol=1e-6):
            raise _Wrong("these are the first two *rows* of R_z (pytorch3d's layout); the lab keeps columns")
        raise _Wrong(f"at phi = {phi:.3f} rad your code is not the first two columns of R_z(phi)")
    return "the first two columns of R_z(φ), at five angles."


@_exercise("01.2", "a function `answer(r6_rows)` that turns rows-layout 6D codes "
                   "(shape (..., 6)) into the lab's columns layout, without calling rot.rot6d_to_matrix")
def _ex01_2(answer):
    f = _callable(answer, "rows 6D -> columns 6D")
    R = _random_rotations(200, seed=1)
    rows = torch.cat([R[..., 0, :], R[..., 1, :]], dim=-1)
    original = rot.rot6d_to_matrix

    def forbidden(*a, **k):
        raise _Wrong("your function calls rot.rot6d_to_matrix (a full decode); build the missing numbers "
                     "with one cross product instead")
    rot.rot6d_to_matrix = forbidden
    try:
        got = _tensor(f(rows))
    finally:
        rot.rot6d_to_matrix = original
    if got.shape != rows.shape:
        raise _Wrong(f"for input of shape {tuple(rows.shape)} your function returned shape {tuple(got.shape)}")
    if torch.allclose(got, rows, atol=1e-6):
        raise _Wrong("that returns the rows unchanged")
    if not torch.allclose(rot.rot6d_to_matrix(got), R, atol=1e-6):
        perm = any(torch.allclose(got, rows[..., list(p)], atol=1e-6)
                   for p in ([0, 3, 1, 4, 2, 5], [0, 3, 4, 1, 2, 5]))
        if perm:
            raise _Wrong("re-ordering the six numbers is not enough: each column needs an entry of the third row")
        raise _Wrong("decoding your columns code does not give back the rotations (tried 200 random ones)")
    return "your columns code decodes to the original rotation for 200 random rotations, with no full decode."


@_exercise("01.3", "the 4 numbers an L2 regressor predicts (its best constant answer) when the quaternion target is q "
                   "or -q at random, e.g. [w, x, y, z]")
def _ex01_3(answer):
    got = _tensor(answer).reshape(-1)
    if got.numel() != 4:
        raise _Wrong(f"a quaternion has 4 numbers; yours has {got.numel()}")
    if got.abs().max() < 1e-6:
        return ("the mean of q and -q: the target is not a function of the input, so L2 regression averages "
                "the two signs away. Sign-canonicalising (w ≥ 0) makes it a function, discontinuous at 180°.")
    if abs(got.norm().item() - 1) < 1e-3:
        raise _Wrong("a unit quaternion is one of the two targets; with q and -q equally likely, "
                     "what minimises the expected squared error?")
    raise _Wrong("minimise E|p - t|² over p, where t is q or -q with probability 1/2 each")


# --- 02 canonical frame ----------------------------------------------------------------------------


@_exercise("02.1", "the 3x3 rotation of the canonical frame of an already canonical clip, e.g. f2.rotation")
def _ex02_1(answer):
    got = _tensor(answer)
    if got.shape != (3, 3):
        raise _Wrong(f"a rotation is 3 x 3; yours has shape {tuple(got.shape)}")
    if torch.allclose(got, torch.eye(3, dtype=got.dtype), atol=1e-4):
        return "the identity: the first pelvis is already at 0 and the hips already along +X."
    if torch.allclose(got @ got.T, torch.eye(3, dtype=got.dtype), atol=1e-4):
        raise _Wrong("that is a rotation, but canonicalising a canonical clip should change nothing")
    raise _Wrong("that is not even a rotation (R Rᵀ ≠ I)")


@_exercise("02.2", "the largest pelvis difference in metres between `canonicalize(walk[10:])[0].trans` "
                   "and `canonicalize(walk)[0][10:].trans` (walk = lab.data.load_sample('walk'))")
def _ex02_2(answer):
    walk = load_sample("walk")
    truth = (canonicalize(walk[10:])[0].trans - canonicalize(walk)[0][10:].trans).abs().max().item()
    return _close_number(
        answer, truth, max(0.01, 0.02 * truth),
        "not 0: a crop has its own first frame, hence its own origin and heading. Crops must be canonicalised "
        "after cropping.",
        "too small: compare the two pelvis paths frame by frame (max of the absolute difference)",
        "too large: take the max absolute difference of the two `.trans` tensors, in metres")


@_exercise("02.3", "a function `answer(phi, r)` returning |R_z(phi) r - r| "
                   "(metres) for an angle phi in radians and a 3-vector r")
def _ex02_3(answer):
    f = _callable(answer, "(phi, r) -> a length")
    g = torch.Generator().manual_seed(2)
    for _ in range(6):
        phi = float(torch.empty(1).uniform_(-math.pi, math.pi, generator=g))
        r = torch.randn(3, generator=g, dtype=torch.float64) * 0.2
        Rz = rot.rotation_about_z(torch.tensor(phi)).to(torch.float64)
        truth = (Rz @ r - r).norm().item()
        got = _number(f(phi, r))
        if abs(got - truth) > 1e-6:
            if abs(got - 2 * abs(math.sin(phi / 2)) * r.norm().item()) < 1e-6:
                raise _Wrong("only the horizontal part of r moves under a turn about Z")
            raise _Wrong(f"at phi = {phi:.2f} rad your length is off by {abs(got - truth):.3g} m")
    return "2|sin(φ/2)|·|r_xy| (checked at six random turns and offsets)."


# --- 03 ELBO -------------------------------------------------------------------------------------

_KL_CHOICES = {
    "a": "KL(q(Z) || p(Z | X)): that is the KL term inside the ELBO, not the gap",
    "c": "the order matters: the gap is an expectation under q",
    "d": "the gap is 0 only for one q; for any other q the bound is strict",
}


@_exercise("03.1", "a letter: the gap log p(x_i | X) - ELBO_i(q) equals (a) KL(q || p(Z|X)), (b) KL(q || p(Z|x_i,X)), "
                   "(c) KL(p(Z|x_i,X) || q), (d) 0")
def _ex03_1(answer):
    return _choice(answer, "b", _KL_CHOICES,
                   "the gap is the KL from q to the posterior that has seen x_i (Bayes' rule in the log).")


@_exercise("03.2", "the variance of the one-sample Monte Carlo estimate of ELBO_i(q) when q "
                   "is the true posterior (a number)")
def _ex03_2(answer):
    return _close_number(answer, 0.0, 1e-9,
                         "at the true posterior the log-weight is the constant log p(x_i | X), for every sample.",
                         "a variance is never negative", "what does Jensen's equality condition say about W(Z)?")


def _gauss_inputs(seed: int):
    g = torch.Generator().manual_seed(seed)
    dz, dx = 3, 2
    return (torch.randn(dx, dz, generator=g, dtype=torch.float64), _spd(dz, g), _spd(dx, g))


@_exercise("03.3", "a function `answer(H, P0, R)` (torch float64 matrices) returning the covariance of x_i generated "
                   "by sampling Z ~ q* and decoding")
def _ex03_3(answer):
    f = _callable(answer, "(H, P0, R) -> covariance")
    for seed in (0, 1, 2):
        H, P0, R = _gauss_inputs(seed)
        S_post = torch.linalg.inv(torch.linalg.inv(P0) + H.T @ torch.linalg.inv(R) @ H)
        truth = H @ S_post @ H.T + R
        got = _tensor(f(H, P0, R))
        if got.shape != truth.shape:
            raise _Wrong(f"x_i has {truth.shape[0]} dimensions here, "
                         f"so a {truth.shape[0]}x{truth.shape[0]} covariance; "
                         f"yours has shape {tuple(got.shape)}")
        if torch.allclose(got, H @ P0 @ H.T + R, atol=1e-8):
            raise _Wrong("that is the true predictive covariance (Z from the prior), not Z from q*")
        if not torch.allclose(got, truth, atol=1e-8):
            raise _Wrong("not the covariance of H Z + v for Z ~ q* = N(m0, S_post) and noise v ~ N(0, R)")
    return "H S_post Hᵀ + R, smaller than the true H P0 Hᵀ + R: the predictive encoder under-disperses."


@_exercise("03.4", "a function `answer(H, P0, R)` (torch float64 matrices) returning the average gap "
                   "E[KL(q* || p(Z | x_i, X))] in nats")
def _ex03_4(answer):
    f = _callable(answer, "(H, P0, R) -> a number")
    for seed in (0, 1, 2):
        H, P0, R = _gauss_inputs(seed)
        truth = 0.5 * torch.trace(torch.linalg.inv(R) @ H @ P0 @ H.T).item()
        got = _number(f(H, P0, R))
        if abs(got - truth) > 1e-8 * max(1, abs(truth)):
            if abs(got - 2 * truth) < 1e-8 * max(1, truth):
                raise _Wrong("off by a factor 2: a Gaussian KL carries a 1/2")
            raise _Wrong(f"for one of the checker's (H, P0, R) your gap is {got:.4g} nats, which is "
                         f"{'too large' if got > truth else 'too small'}")
    return "½ tr(R⁻¹ H P0 Hᵀ): half the signal-to-noise ratio of the next observation."


# --- 04 Charbonnier KL ---------------------------------------------------------------------------


@_exercise("04.1", "the limit of s - Psi(s) as s -> infinity (a number)")
def _ex04_1(answer):
    return _close_number(answer, 1.0, 1e-9,
                         "s - Ψ(s) = 1 - 1/(s + √(1+s²)) rises to 1: Ψ is never more than 1 nat below s.",
                         "too small: write s - Ψ(s) = 1 + s - √(1+s²) and rationalise",
                         "too large: s - Ψ(s) = 1 + s - √(1+s²), and √(1+s²) > s")


@_exercise("04.2", "a pair of functions (dpsi, d2psi) giving Psi'(s) and Psi''(s) for a float64 tensor s")
def _ex04_2(answer):
    try:
        d1, d2 = answer
    except (TypeError, ValueError) as e:
        raise _Wrong("expected a pair (dpsi, d2psi) of functions") from e
    _callable(d1, "dpsi"), _callable(d2, "d2psi")
    s = torch.tensor([0.0, 0.3, 1.0, 2.5, 10.0, 300.0], dtype=torch.float64)
    g1, g2 = _tensor(d1(s), "dpsi(s)"), _tensor(d2(s), "d2psi(s)")
    t1, t2 = charbonnier_grad(s), (1 + s**2) ** -1.5  # Psi' as lab.losses.kl writes it once
    if torch.allclose(g1, -t1, atol=1e-9):
        raise _Wrong("Ψ'(s) has the wrong sign (the paper prints a minus sign): Ψ increases for s > 0")
    if not torch.allclose(g1, t1, atol=1e-9):
        raise _Wrong("Ψ'(s) is off: differentiate √(1+s²) - 1 with the chain rule")
    if not torch.allclose(g2, t2, atol=1e-9):
        raise _Wrong("Ψ'(s) is right, Ψ''(s) is not: use the quotient rule on s/√(1+s²)")
    return "Ψ' = s/√(1+s²) < 1 and Ψ'' = (1+s²)^(-3/2) > 0, checked at six points up to s = 300."


@_exercise("04.3", "a function `answer(mu, v)` returning u(mu, v) = E[z**4] for z ~ N(mu, v) (v the variance)")
def _ex04_3(answer):
    f = _callable(answer, "(mu, v) -> a number")
    for mu, v in ((0.0, 1.0), (0.7, 0.3), (-1.5, 2.0), (2.0, 0.01)):
        truth = mu**4 + 6 * mu**2 * v + 3 * v**2
        got = _number(f(mu, v))
        if abs(got - truth) > 1e-8 * max(1, truth):
            raise _Wrong(f"at mu = {mu}, v = {v} your u is {'too large' if got > truth else 'too small'}; "
                         "it must satisfy ∂u/∂v = ½ ∂²u/∂μ² and u(μ, 0) = μ⁴")
    return "μ⁴ + 6μ²v + 3v²; check: ∂ᵥu = 6μ² + 6v = ½ ∂²_μ u."


@_exercise("04.4", "a function `answer(x, sigma2, lam)` returning the optimum "
                   "(mu_star, v_star) of the standard-KL toy objective")
def _ex04_4(answer):
    f = _callable(answer, "(x, sigma2, lam) -> (mu, v)")
    for x, s2, lam in ((2.0, 1.0, 100.0), (0.5, 0.2, 1.0), (-1.0, 3.0, 0.1)):
        try:
            mu, v = f(x, s2, lam)
        except (TypeError, ValueError) as e:
            raise _Wrong("return a pair (mu_star, v_star)") from e
        mu, v = _number(mu), _number(v)
        tmu, tv = x / (1 + lam * s2), lam * s2 / (1 + lam * s2)
        if abs(mu - tmu) > 1e-9 * max(1, abs(tmu)):
            raise _Wrong(f"mu_star is off at x = {x}, sigma² = {s2}, λ = {lam}: set the μ-derivative to zero")
        if abs(v - tv) > 1e-9:
            raise _Wrong(f"v_star is off at x = {x}, sigma² = {s2}, λ = {lam}: set the v-derivative to zero")
    return "μ* = x/(1+λσ²), v* = λσ²/(1+λσ²); with Ψ, replace λ by λΨ'(KL)."


# --- 05 training the VRNN -----------------------------------------------------------------------


@_exercise("05.1", "the number of steps (an integer) after which the alpha-residual with alpha = 0.9 has covered 90 % "
                   "of the way to a constant f")
def _ex05_1(answer):
    a = _number(answer)
    truth = math.ceil(math.log(0.1) / math.log(0.9))  # 22: 1 - 0.9**k >= 0.9
    if a == truth or abs(a - math.log(0.1) / math.log(0.9)) < 0.2:
        return ("22 steps (1 - 0.9^k ≥ 0.9 from k = ln 0.1 / ln 0.9 ≈ 21.9): the output follows a change of f "
                "over about 0.7 s at 30 fps. The residual smooths, and at the first frame it hides most of an "
                "untrained network's arbitrary f (no first-frame jump).")
    if a == 10:
        raise _Wrong("10 = 1/(1 - α) is the time constant: after 10 steps 1 - 0.9^10 ≈ 65 % of the way is covered")
    if a == 1:
        raise _Wrong("one step is enough only with α = 0 (no residual); with α = 0.9 each step covers 10 % "
                     "of what is left")
    raise _Wrong("too few: after k steps x_k = 1 - α^k of the way; solve 1 - 0.9^k ≥ 0.9 for the smallest k"
                 if a < truth else "too many: after k steps x_k = 1 - α^k of the way; solve 1 - 0.9^k ≥ 0.9")


@_exercise("05.2", "the KL of a whole sequence s (nats, a number) at which Psi'(s) = 0.9, "
                   "i.e. Psi pushes on the KL with 90 % of the standard KL's gradient")
def _ex05_2(answer):
    truth = 0.9 / math.sqrt(1 - 0.81)  # s / sqrt(1 + s^2) = 0.9
    a = _number(answer)
    if abs(a - 0.9) < 1e-3:
        raise _Wrong("0.9 is Ψ'(s), not s: solve s/√(1+s²) = 0.9 for s")
    return _close_number(
        a, truth, 0.01,
        "s = 0.9/√0.19 ≈ 2.06 nats: Ψ eases the pressure on the posterior noticeably only when a whole "
        "sequence carries a couple of nats, once nearly every latent unit has collapsed. The shipped model "
        "carries hundreds per sequence, where Ψ' = 1 to within 10⁻⁵: Ψ trains like the standard KL there.",
        "too small: at that KL Ψ' is still below 0.9 (Ψ'(s) = s/√(1+s²) rises with s)",
        "too large: at that KL Ψ' is already above 0.9; solve s/√(1+s²) = 0.9 for s")


@_exercise("05.3", "the largest absolute difference (a number) between `m(walk, eps=z).pred` "
                   "and `m.predict(walk, eps=z)` for an untrained model with the paper's posterior "
                   "(posterior_sees_next=False), z = zero noise")
def _ex05_3(answer):
    a = _number(answer)
    if math.isnan(a) or a < 0:
        raise _Wrong("a largest absolute difference is a number >= 0")
    if a <= 1e-6:
        return ("0: with the paper's posterior, which sees only the past, `model(x).pred` *is* the one-step "
                "prediction `predict` makes; there is nothing to cheat with. Only a posterior that sees the "
                "target (the shipped wiring) makes the two differ.")
    raise _Wrong("not 0: did the model keep posterior_sees_next=True (the shipped wiring, whose posterior "
                 "sees the target)? Build it with dataclasses.replace(small, posterior_sees_next=False, "
                 "prior_process='white')")


# --- 06 rollouts ---------------------------------------------------------------------------------


def _shipped_model():
    torch.set_num_threads(1)  # as the notebooks run it: the rollouts repeat the student's exactly
    return load_pretrained()


@_exercise("06.1", "the divergence time in seconds (`divergence_time(ms, ref.divergence_threshold)`; "
                   "inf if they never diverge) of 6 samples of 20 s from frame 60 of dance_b, random seed 0")
def _ex06_1(answer):
    a = _number(answer)
    if a <= 0:
        raise _Wrong("at the seed frame, which every sample shares, the samples are 0 apart: a divergence time "
                     "is > 0 (or inf)")
    _, ms = make_rollouts(_shipped_model(), RolloutRequest("dance_b", 60, 1, 6, 20.0, 0))
    truth = divergence_time(ms, benchmark_reference().divergence_threshold)
    if math.isinf(truth):
        if math.isinf(a):
            return "they never pass the line in 20 s: the noise hardly changes the motion from this seed."
        raise _Wrong("with the exercise's settings (dance_b, frame 60, 6 samples, 20 s, seed 0) the samples "
                     "never pass the line; divergence_time returns inf")
    if abs(a - truth) <= 0.5 / 30 + 1e-9:
        return ("samples from one frame share everything but their noise, and how soon they part depends on "
                "how much the seed pose constrains what comes next; compare with the walk seed's time above.")
    raise _Wrong("not what the exercise's samples give: use app.clip 'dance_b', seed frame 60, 1 given frame, "
                 "6 samples, 20 s, random seed 0, then divergence_time(app.generate(), ref.divergence_threshold)")


@_exercise("06.2", "the list of the measures that fail (`assess(m).failed()`) for a 2-minute rollout, seed 0, "
                   "from the middle frame of cartwheel")
def _ex06_2(answer):
    if isinstance(answer, str) or not hasattr(answer, "__iter__"):
        raise _Wrong("expected a list of measure names, e.g. ['jitter'] (or [] if every measure passes)")
    got = {str(a) for a in answer}
    clip = load_sample("cartwheel").resample(30.0)
    k = len(clip) // 2
    verdict = assess(rollout(_shipped_model(), clip[k : k + 1], 2 * 60 * 30, seed=0)[0])
    truth = set(verdict.failed())
    unknown = got - set(verdict.measures)
    if unknown:
        raise _Wrong(f"not measures of the verdict: {', '.join(sorted(unknown))} "
                     f"(they are: {', '.join(verdict.measures)})")
    if got == truth:
        return ("what fails (if anything) is where the rollout leaves the range of real motion, and the "
                "verdict's table says by how much; `upright` and the snapshots say whether the body got back "
                "on its feet.")
    if got - truth:
        raise _Wrong(f"{', '.join(sorted(got - truth))} pass{'es' if len(got - truth) == 1 else ''}: "
                     "look at the verdict's table (assess(m).table())")
    raise _Wrong("a measure fails that your list does not name: look at the verdict's table (assess(m).table())")


@_exercise("06.3", "the ratio (a number) of the 10-minute walk rollout's fastest joint speed, "
                   "angular_speed(long).max(), to the corpus's angular_speed_p999")
def _ex06_3(answer):
    a = _number(answer)
    if not a > 0:
        raise _Wrong("a ratio of two speeds is a positive number")
    walk = load_sample("walk").resample(30.0)
    long = rollout(_shipped_model(), walk[:1], 10 * 60 * 30, seed=0)[0]
    p999 = reference_stats(load_corpus("train", fps=30.0), fps=30.0).angular_speed_p999
    truth = float(angular_speed(long).max()) / p999
    if abs(a - truth) <= 0.02 * truth:
        verdict = ("below the 1.5 × line of the stability check (`lab.eval.rollout_stats`): no frame spins faster "
                   "than it allows" if truth <= 1.5 else "above the 1.5 × line of the stability check "
                   "(`lab.eval.rollout_stats`): it flags the fastest frames")
        return f"the fastest joint of ten minutes turns at {truth:.2f} × the corpus's 99.9th percentile, {verdict}."
    if abs(a - 1.5 * truth) <= 0.03 * truth or abs(a - truth / 1.5) <= 0.02 * truth:
        raise _Wrong("divide by angular_speed_p999 itself, not by 1.5 × it")
    raise _Wrong("too small: take the maximum over all frames and joints of angular_speed(long)" if a < truth else
                 "too large: divide the rollout's fastest joint speed by stats_ref.angular_speed_p999")


# --- 07 evaluation -------------------------------------------------------------------------------


@_exercise("07.1", "the pair (pser, pskld) that `dance_b` played backwards gets against the real clip")
def _ex07_1(answer):
    try:
        a, b = answer
    except (TypeError, ValueError) as e:
        raise _Wrong("expected a pair (pser, pskld)") from e
    if abs(_number(a)) < 1e-3 and abs(_number(b)) < 1e-3:
        return ("0 and 0: reversing time leaves every power spectrum unchanged, so the frequency metrics cannot "
                "see the order of the frames.")
    raise _Wrong("compute them with M.frequency_metrics(real.flip(0), real); what does reversing time do to |FFT|?")


@_exercise("07.2", "the PSER (a number) of a rollout that has converged to a still pose: "
                   "take dance_b frozen at its first frame")
def _ex07_2(answer):
    real = dict(E.test_features(30.0))["dance_b"]
    truth = M.pser(real[:1].expand(len(real), -1), real)
    a = _number(answer)
    if abs(a - truth) <= 0.03 or abs(a + 1) <= 0.03:
        return (f"about -1 ({truth:+.2f} for the frozen dance_b: features that are ~0 in every frame keep the flat "
                "spectrum of the 1e-8 floor): a still pose has only DC power, the worst value on the "
                "'lack of variation' side.")
    if a > 0:
        raise _Wrong("PSER > 0 means a flatter spectrum than the real one (noise); a still pose has the opposite")
    raise _Wrong("a still pose puts (almost) all its power in the DC bin: what is its spectral entropy, and "
                 "PSER = H_gen / H_real - 1?")


@_exercise("07.3", "a pair of strings (noise, freezing), each 'forward' (KL(gen||real), PSKLD) or 'reverse' "
                   "(KL(real||gen)): the direction that punishes noise more, and the one that punishes freezing more")
def _ex07_3(answer):
    try:
        noise, freeze = (str(a).strip().lower() for a in answer)
    except (TypeError, ValueError) as e:
        raise _Wrong("expected a pair of strings, e.g. ('forward', 'forward')") from e
    allowed = {"forward", "reverse"}
    if {noise, freeze} - allowed:
        raise _Wrong("each entry must be 'forward' or 'reverse'")
    if noise != "forward":
        raise _Wrong("for noise: which direction weighs by the generated spectrum, where noise adds power?")
    if freeze != "reverse":
        raise _Wrong("for freezing: which direction weighs by the real spectrum, where the frozen clip has ~no power?")
    return "noise: forward (gen||real); freezing: reverse (real||gen)."


# --- 08 ablations -------------------------------------------------------------------------------


@_exercise("08.1", "a letter: as alpha -> 1 teacher-forced e_rec tends to (a) 0, (b) the copy-the-last-frame error, "
                   "(c) the constant-velocity error, (d) a value that depends on the network")
def _ex08_1(answer):
    return _choice(answer, "b", {
        "a": "the prediction tends to the input frame, which is not the target frame",
        "c": "with α → 1 the prediction is the last frame itself, not an extrapolation",
        "d": "the network's output is multiplied by 1 - α → 0",
    }, "the prediction tends to the input frame, whatever the network does, so a low e_rec says nothing "
       "about the rollout.")


@_exercise("08.2", "a letter: a larger lambda_KL can lower diversity because (a) the decoder gets more noise, "
                   "(b) fewer latent units stay active, so samples differ only where the decoder ignores them, "
                   "(c) the RNN forgets the seed, (d) training diverges")
def _ex08_2(answer):
    return _choice(answer, "b", {
        "a": "the noise comes from z, and a strong KL makes q match N(0, I): where does that noise go?",
        "c": "forgetting the seed would make samples differ more, not less",
        "d": "training is stable at λ = 100 here; look at the active-unit count",
    }, "a strong KL makes it cheapest to set q = N(0, I) for most units, so z stops carrying information.")


@_exercise("08.3", "the ratio Psi'(50) / 1 of the Charbonnier gradient to the standard KL's gradient "
                   "at s = 50 nats (a number)")
def _ex08_3(answer):
    return _close_number(answer, 50 / math.sqrt(2501), 5e-5,
                         "≈ 0.9998: at tens of nats Ψ pushes almost exactly like the standard KL, so it cannot "
                         "prevent collapse there (notebook 04 shows it does not).",
                         "too small: Ψ'(s) = s/√(1+s²) tends to 1 for large s",
                         "a ratio above 1? Ψ'(s) = s/√(1+s²) < 1")


# --- 09 naturalness study ------------------------------------------------------------------------


@_exercise("09.1", "a letter: controls are coloured grey/red at a random prefix "
                   "(a) so that colour and split point carry no information about the source, "
                   "(b) to make them look generated, (c) because the paper's controls are generated clips, "
                   "(d) to test colour blindness")
def _ex09_1(answer):
    return _choice(answer, "a", {
        "b": "the goal is not to fool raters about the controls, but to leave them nothing else to rate",
        "c": "the controls are real motion capture",
        "d": "the colours are the paper's given/generated convention, not a perception test",
    }, "otherwise raters would rate the label, not the motion.")


@_exercise("09.2", "a letter: the simulated raters score 'backwards' (a) like the ground truth, "
                   "since they cannot see reversal, (b) below the ground truth, "
                   "because of the jump where the reversed part starts, not the reversal itself, "
                   "(c) below, because they detect reversed feet")
def _ex09_2(answer):
    return _choice(answer, "b", {
        "a": "run the study: they do score it lower. Why, if speeds and foot sliding are unchanged by reversal?",
        "c": "the simulated raters see only motion statistics (speed, acceleration, sliding), "
             "which reversal leaves alone",
    }, "reversal is invisible to motion statistics; the jump to the clip's last pose is not. People would see both.")


@_exercise("09.3", "a letter: to detect a difference Delta of means with rating spread sigma, "
                   "the number of ratings needed grows like (a) sigma/Delta, (b) (sigma/Delta)**2, "
                   "(c) Delta/sigma, (d) log(sigma/Delta)")
def _ex09_3(answer):
    return _choice(answer, "b", {
        "a": "the standard error of a mean falls like 1/√n, not 1/n",
        "c": "a larger difference needs fewer ratings, not more",
        "d": "the standard error falls like 1/√n, a power law",
    }, "the standard error σ/√n must be well below Δ, so n ∝ (σ/Δ)².")


# --- 02b corpus ----------------------------------------------------------------------------------


@_exercise("02b.1", "the name (a string) of the category with the fewest minutes in the corpus's training split")
def _ex02b_1(answer):
    minutes = minutes_by(corpus_manifest(), "category", split="train")
    fewest = min(minutes, key=minutes.get)
    a = str(answer).strip().lower()
    if a == fewest.lower():
        return f"{fewest}: {minutes[fewest]:.1f} min of {sum(minutes.values()):.1f}."
    if a in (k.lower() for k in minutes):
        return _wrong_category(a, minutes)
    raise _Wrong(f"not a category of the corpus; they are: {', '.join(sorted(minutes))}")


def _wrong_category(a, minutes):
    m = next(v for k, v in minutes.items() if k.lower() == a)
    raise _Wrong(f"that category has {m:.1f} min in the training split; another has fewer "
                 "(lab.data.corpus.minutes_by(corpus_manifest(), 'category', split='train'))")
