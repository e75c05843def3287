"""The paper's C-model: a cross-conditional two-stream variational RNN (Sec. 3.2, Fig. 2).

Wiring (one frame i -> prediction of frame i+1; t = translation stream, p = pose stream;
[a, b] is concatenation; sigma = Swish; every quantity below is per batch element):

    input        r_i = representation of x_i (135): [dx_i, dy_i, z_i | 22 x 6D]   (see below)
    normalise    n_i = (r_i - mean) / std                       (training-data statistics)
    embed        e^t_i = sigma(W^t n^t_i),   e^p_i = sigma(W^p n^p_i)
    encoder      h^t_i = RNN^t_enc([e^t_i, e^p_i], h^t_{i-1})    <- each stream sees the other
                 h^p_i = RNN^p_enc([e^p_i, e^t_i], h^p_{i-1})
    posterior    (mu^s_i, logvar^s_i) = Linear(h^s_i)            q(z^s_{i+1} | X_{1:i})
    sample       z^s_{i+1} = mu^s_i + exp(logvar^s_i / 2) * eps,  eps ~ N(0, I)
    decoder      d^t_i = sigma(V^t [z^t_{i+1}, z^p_{i+1}]),   d^p_i = sigma(V^p [z^p_{i+1}, z^t_{i+1}])
                 g^s_i = RNN^s_dec(d^s_i, g^s_{i-1})            <- "latent sequence up to now"
                 f^s_i = Linear(sigma(Linear(g^s_i)))
    alpha-res.   n^s_{i+1} = alpha n^s_i + (1 - alpha) f^s_i     (fixed alpha, 0.9 default)
    output       r_{i+1} = n_{i+1} * std + mean;  pose 6D as is (orthonormalised when it
                 becomes a rotation, and in ``step`` before it is fed back); translation back
                 from the representation.

The cross-conditioning is by concatenation in both the encoders (the other stream's frame
embedding) and the decoders (the other stream's latent sample).

Translation representation (``trans_input``): ``"velocity"`` (default) feeds the pelvis's
horizontal displacement since the previous frame (dx, dy) and its height z instead of the
absolute x, y; the alpha-residual then acts on (dx, dy, z) and x, y are integrated. A
perpetual rollout drifts arbitrarily far from the origin, and absolute x, y would leave the
training range within seconds. ``"heading"`` (the lab's option) also turns that displacement
and the root orientation into the body's own frame of the previous frame
(``lab.models.common.heading_repr``): a forward walk is then the same numbers whichever way the
body faces. ``"absolute"`` is the paper read literally (the alpha-residual acts on the pelvis
position in the canonical frame).

Generation (Sec. 3.3): z is drawn from the *inference posterior* computed on the model's own
previous output; there is no separate prior network. ``step`` runs the same computation with
the two streams fused into block-diagonal matmuls (fewer, larger ops: a 10-minute rollout is
18 000 steps); a test checks it against ``forward``.

Training note. The decoder sees only z, so everything about the current frame that the
prediction needs beyond the alpha-residual's 0.9 n_i must pass through the posterior -- and
pays KL for it. With the L1 of Eq. 3 in raw units (metres, 6D) the KL wins and the posterior
collapses (the model then does ~0.9 n_i + 0.1 f, worse than copying the last frame); the lab
therefore measures the L1 in units of each feature's one-step change (``lab.losses``,
``rec_units="step"``), keeping lambda_KL = 1, Psi of Eq. 7 and no annealing.

What the paper's posterior cannot do. q(z_{i+1} | X_{1:i}) sees only the past (the paper's
"the encoder performs prediction", Eq. 2), so a sample of z carries nothing about which of
the possible next frames the data took: under an L1 loss the decoder learns to ignore the
noise and predict the median next frame, and a rollout of median predictions settles into one
pose. Two options of the lab (off by default, the paper's model) change that:
``decoder_sees_frame`` gives the decoders the current frame directly (then nothing needs to
pass through z, and the posterior collapses to the prior entirely), and
``posterior_sees_next`` lets the posterior see the frame it predicts -- a conditional VAE whose
z carries the part of the next frame the past does not determine, with generation drawing z
from N(0, I). ``lab/pretrained/ABLATION.md`` has the ablation of each. Drawn afresh every frame,
N(0, I) hands the decoder codes that jump from frame to frame, where the posterior's codes of real
motion change slowly; ``prior_process="fitted"`` (the shipped model) draws z instead from a
Gaussian process fitted to those codes after training (``lab.models.latent_process``).

More options (off in the paper's model; the shipped one uses ``residual="linear_except_step"``
below; ``lab/pretrained/OPTIONS.md`` measures what the earlier ones buy on top of the recipe
shipped until 2026-12-17, the last rows of ``ABLATION.md`` and the README's scratch runs the
later ones): ``learned_prior`` gives that
conditional VAE a prior that sees the past, p(z_{i+1} | X_{1:i}) -- a VRNN's prior, computed by
the head the paper calls its posterior -- so the prior mean is a forecast and the KL pays only
for what the past does not determine; ``residual="velocity"`` applies the alpha-residual to the
one-step change instead of the representation, so that an output f = 0 continues the current
motion (with "alpha", f must re-synthesise 10 % of every feature each frame, which limits how
precise a one-step forecast can be). Two more concern the height: ``height="lowest_joint"``
makes the vertical feature the body's lowest joint's height instead of the pelvis's (the pelvis
then follows the predicted legs through forward kinematics), and ``residual="velocity_grounded"``
is "velocity" for every feature but that height, which keeps the "alpha" pull;
``residual="pose_velocity"`` is "velocity" for the joint rotations only (the root's step and
height keep "alpha": their velocity form integrates its errors into a runaway).
``residual="extrapolated"`` keeps the alpha-residual's pull but centres it on the linear
extrapolation instead of the last frame, x_i = alpha (2 x_{i-1} - x_{i-2}) + (1 - alpha) f, so
that f need not re-synthesise the velocity (with "alpha" f ~ x + 10 dx; here f ~ x + dx +
10 ddx) and the recurrence stays damped (without f, the roots of r^2 - 2 alpha r + alpha have
modulus sqrt(alpha) < 1); ``residual="pose_extrapolated"`` does so for the joint rotations only.
``residual="linear"`` centres the pull on a better linear forecast than that: per feature,
x_i = alpha (x_{i-1} + a (x_{i-1} - x_{i-2}) + b (x_{i-2} - x_{i-3})) + (1 - alpha) f, with (a, b)
the least-squares fit of each feature's next change from its last two changes on the training
windows (``fit_normalization`` fits them beside the normalisation statistics). Why: on the test
subjects that fitted forecast alone is 19 % below constant velocity (one-step e_rec 0.0058
against 0.0072; the joint rotations' changes are far less persistent than a constant velocity
assumes, a median a + b of 0.62), and with "extrapolated" the network adds hardly anything
to its base (given the true code, its one-step error is constant velocity's own).
``residual="pose_linear"`` does so for the joint rotations only (the root's three as in "alpha"),
``residual="linear_except_step"`` for every feature but the horizontal step (dx, dy), which keeps
"alpha" (on the test subjects the base of "pose_linear" alone is worse than constant velocity,
0.0073 and 0.0086 m, because it copies the pelvis height; this one's is 0.0061 and 0.0060 m).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..motion import POSE_DIM, TRANS_DIM
from ..motion.features import FeatureConfig
from .common import (
    ModelOutput,
    SequenceModel,
    Swish,
    alpha_residual,
    features_heading,
    heading_repr,
    integrate_heading_repr,
    integrate_velocity_repr,
    lowest_joint_drop,
    normalize_6d,
    register_model,
    relative_posterior,
    rotate_features_z,
    velocity_repr,
)
from .latent_process import WHITE, fit_latent_process, latent_process_sequence, latent_process_step

__all__ = ["VRNNConfig", "TwoStreamVRNN", "fit_linear_forecast"]


@dataclass
class VRNNConfig(FeatureConfig):
    """Hyper-parameters of ``TwoStreamVRNN``. The defaults are the lab's small CPU model.
    The representation choices (``floor_height``, ``rotate_z``) are ``FeatureConfig``'s.

    ``VRNNConfig.paper_scale()`` gives widths at the paper's scale: the paper states widths only
    for its QuaterNet baselines (GRU hidden 1000, noise 32, A.1); we use those for both streams.
    """

    rnn: str = "gru"  # "gru" or "lstm"
    alpha: float = 0.9  # alpha-residual; 0 = none. Fixed, not learned.
    trans_input: str = "velocity"  # "velocity", "heading" or "absolute" (see module docstring)
    trans_embed: int = 32
    pose_embed: int = 128
    trans_hidden: int = 64
    pose_hidden: int = 256
    trans_latent: int = 8
    pose_latent: int = 32
    project_6d: bool = True  # orthonormalise fed-back 6D in step()
    # The decoders also see the current frame's embeddings (the lab's option; the paper's
    # decoders see only z, Fig. 2): d^t_i = sigma(V^t [z^t_i, z^p_i, e^t_i, e^p_i]) and likewise
    # for the pose. See the module docstring's training note for why.
    decoder_sees_frame: bool = False
    # The posterior of z_{i+1} also sees the frame it is to predict, x_{i+1} (a conditional VAE,
    # as in Ling et al. 2020's motion VAE; the lab's option): q(z_{i+1} | X_{1:i}, x_{i+1}) =
    # N(mu, sigma^2) with (mu, log sigma^2) = Linear([h^s_i, e^t_{i+1}, e^p_{i+1}]). Generation
    # then draws z from the prior N(0, I), the distribution the KL pulls the posterior to. The
    # paper's posterior (False) sees only the past, so z cannot carry what happens next (see the
    # module docstring).
    posterior_sees_next: bool = False
    # With posterior_sees_next: the posterior also sees the change it is to explain, an embedding
    # of (n_{i+1} - n_i) / c with c each feature's mean |n_{i+1} - n_i| on the training clips
    # (buffer ``change_scale``, set by ``fit_normalization``). The lab's option. Why: the frame's
    # own embedding holds the pose, and the next frame differs from the current one by a few
    # hundredths of a feature's spread, so a code computed from the two embeddings carries that
    # difference only as a small difference of large numbers (``lab.eval.benchmark.decoder_ceiling``
    # measures what the decoder makes of the code). Generation does not use the posterior.
    posterior_sees_change: bool = False
    # With posterior_sees_next: z's prior is learned, p(z_{i+1} | X_{1:i}) = N(mu, sigma^2) with
    # (mu, log sigma^2) = Linear(h^s_i) -- the head the paper calls its posterior (Eq. 2), now the
    # prior of a posterior that also sees x_{i+1}; the KL is KL(q || p) (a VRNN's, Chung et al.
    # 2015), and generation samples p on the model's own output, as the paper's Sec. 3.3 does.
    # False: the prior is N(0, I).
    learned_prior: bool = False
    # What the alpha-residual smooths: "alpha" (the paper) the representation itself,
    # n_{i+1} = alpha n_i + (1 - alpha) f_i; "velocity" (the lab's option) its one-step change,
    # n_{i+1} = n_i + alpha (n_i - n_{i-1}) + (1 - alpha) f_i (n_0 - n_{-1} = 0 at a sequence's
    # first frame), so a network output of 0 continues the current motion instead of pulling
    # every feature 10 % of the way to f each frame. "velocity_grounded": "velocity" for every
    # feature but the vertical one (index 2), which keeps "alpha" -- a height that integrates its
    # own change drifts off the floor over a long rollout, one pulled towards f stays where f puts it.
    # "pose_velocity": "velocity" for the 132 joint-rotation features only, the root's three keep
    # "alpha" (``ALPHA_FEATURES``). "extrapolated": the "alpha" pull centred on the linear
    # extrapolation, n_{i+1} = alpha (2 n_i - n_{i-1}) + (1 - alpha) f_i; "pose_extrapolated" the
    # same for the joint rotations, "alpha" for the root's three (``EXTRAPOLATED_FEATURES``).
    # "linear": the pull centred on a linear forecast fitted to the training windows,
    # n_{i+1} = alpha (n_i + a (n_i - n_{i-1}) + b (n_{i-1} - n_{i-2})) + (1 - alpha) f_i, with the
    # per-feature (a, b) in the buffer ``forecast_coef`` (``fit_normalization`` fits it);
    # "pose_linear" the same for the joint rotations, "alpha" for the root's three;
    # "linear_except_step" for every feature but the horizontal step (dx, dy), which keeps "alpha".
    residual: str = "alpha"
    # The decoder's output f is the level the residual pulls towards (above); with ``skip`` = beta
    # > 0 (the lab's option) it is beta n_i + f instead, a skip connection from the current frame,
    # so the network outputs the pull's target relative to beta times the frame it sees. Why: at
    # alpha 0.97 the target must reproduce the current frame to a small fraction of a step, an
    # identity the network learns only approximately, and its error, weighted 1 - alpha, is added
    # to every forecast. beta = 1 leaves no restoring pull but the network's own; in between the
    # pull towards f / (1 - beta) has the rate (1 - alpha)(1 - beta). For the residuals that pull
    # the level ("alpha" and the linear-forecast family); refused for the velocity residuals.
    skip: float = 0.0
    # The vertical root feature the model reads and writes: "pelvis" the pelvis height z; or
    # "lowest_joint" (the lab's option) the height of the body's lowest joint, z - d(pose), with
    # d = ``lowest_joint_drop`` by forward kinematics; the pelvis height of a prediction is then
    # that height plus the predicted pose's own d. Why: with "pelvis" the height is a number of
    # its own that nothing ties to the legs, and a rollout whose height drifts floats or sinks
    # while the legs walk; with "lowest_joint" a bent knee lowers the pelvis by itself, and the
    # alpha-residual pulls the lowest joint's height (0 on the floor) rather than the pelvis's.
    height: str = "pelvis"
    # How generation draws z when the posterior sees the next frame and the prior is N(0, I):
    # "white" (the prior as trained: a fresh z ~ N(0, I) every frame) or "fitted" (the lab's
    # option: a stationary Gaussian process fitted after training to the posterior's codes on
    # real motion -- their mean, variance and frame-to-frame autocorrelation --, with the same
    # N(0, I) training; ``lab.models.latent_process``, ``TwoStreamVRNN.fit_prior_process``).
    prior_process: str = "white"
    # With "fitted" (ignored otherwise): the slow part of the fitted process keeps its code k
    # times longer than the posterior's codes do (phi -> phi^(1/k) at the same variances;
    # ``fit_latent_process``); set before the fit (``lab.train.refit_prior_process`` refits a
    # trained model). The lab's option.
    # Why: the fitted phi of the "linear_except_step" family is only 0.5-0.9 (median 0.66), so z
    # forgets within a few frames; a slower z (k = 2-8) lets those models walk faster and change
    # activity more often without sliding their feet (README, known limitations).
    prior_timescale: float = 1.0

    @classmethod
    def paper_scale(cls, **kw) -> "VRNNConfig":
        base = dict(trans_embed=256, pose_embed=512, trans_hidden=1000, pose_hidden=1000,
                    trans_latent=32, pose_latent=32)
        base.update(kw)
        return cls(**base)

    def __post_init__(self):
        if self.rnn not in ("gru", "lstm"):
            raise ValueError(f"VRNNConfig.rnn must be 'gru' or 'lstm', got {self.rnn!r}")
        if self.trans_input not in TRANS_INPUTS:
            raise ValueError(f"VRNNConfig.trans_input must be one of {TRANS_INPUTS}, got {self.trans_input!r}")
        if not 0.0 <= self.alpha < 1.0:
            raise ValueError(f"VRNNConfig.alpha must be in [0, 1), got {self.alpha}")
        if self.residual not in RESIDUALS:
            raise ValueError(f"VRNNConfig.residual must be one of {RESIDUALS}, got {self.residual!r}")
        if not 0.0 <= self.skip <= 1.0:
            raise ValueError(f"VRNNConfig.skip must be in [0, 1], got {self.skip}")
        if self.skip and self.residual not in ("alpha",) + tuple(EXTRAPOLATED_FEATURES):
            raise ValueError(f"VRNNConfig.skip needs a residual that pulls the level ('alpha' or one of "
                             f"{tuple(EXTRAPOLATED_FEATURES)}), got residual={self.residual!r}")
        if self.height not in HEIGHTS:
            raise ValueError(f"VRNNConfig.height must be one of {HEIGHTS}, got {self.height!r}")
        if self.prior_process not in PRIOR_PROCESSES:
            raise ValueError(f"VRNNConfig.prior_process must be one of {PRIOR_PROCESSES}, got {self.prior_process!r}")
        if not (isinstance(self.prior_timescale, (int, float)) and self.prior_timescale >= 1.0):
            raise ValueError(f"VRNNConfig.prior_timescale must be a number >= 1, got {self.prior_timescale!r}")
        if self.prior_process == "fitted" and (self.learned_prior or not self.posterior_sees_next):
            raise ValueError("VRNNConfig.prior_process='fitted' needs posterior_sees_next=True and learned_prior=False "
                             "(it replaces the N(0, I) prior of that conditional VAE in generation)")
        if self.posterior_sees_change and not self.posterior_sees_next:
            raise ValueError("VRNNConfig.posterior_sees_change needs posterior_sees_next=True (the change is the "
                             "next frame's)")
        if self.learned_prior and not self.posterior_sees_next:
            raise ValueError("VRNNConfig.learned_prior needs posterior_sees_next=True (without it the posterior "
                             "sees only the past, which is what the prior would see)")


TRANS_INPUTS = ("velocity", "heading", "absolute")
ALL_FEATURES = tuple(range(TRANS_DIM + POSE_DIM))
# the features the "extrapolated" residuals pull towards their linear extrapolation 2 x_{i-1} - x_{i-2}
# (the others towards x_{i-1}, as in "alpha"): "pose_extrapolated" leaves the root's three out;
# "linear" pulls every feature towards its fitted forecast (``TwoStreamVRNN.forecast_coef``),
# "pose_linear" the joint rotations (the root's three as in "alpha"), "linear_except_step" every
# feature but the pelvis's horizontal step (dx, dy)
EXTRAPOLATED_FEATURES = {"extrapolated": ALL_FEATURES, "pose_extrapolated": ALL_FEATURES[3:],
                         "linear": ALL_FEATURES, "pose_linear": ALL_FEATURES[3:], "linear_except_step": ALL_FEATURES[2:]}
LINEAR_RESIDUALS = ("linear", "pose_linear", "linear_except_step")  # the residuals with a fitted forecast (``forecast_coef``)
# the features that keep the alpha-residual's "alpha" form under each residual: "alpha" every one,
# "velocity" none, "velocity_grounded" the height, "pose_velocity" the root's three (the pelvis
# step and height: their velocity form integrates its errors into a runaway); the extrapolated
# residuals every one (their pull is "alpha"'s, centred elsewhere)
ALPHA_FEATURES = {"alpha": ALL_FEATURES, "velocity": (), "velocity_grounded": (2,), "pose_velocity": (0, 1, 2),
                  **{k: ALL_FEATURES for k in EXTRAPOLATED_FEATURES}}
RESIDUALS = tuple(ALPHA_FEATURES)
HEIGHTS = ("pelvis", "lowest_joint")
PRIOR_PROCESSES = ("white", "fitted")


def fit_linear_forecast(reps: list[Tensor], ridge: float = 1e-8) -> Tensor:
    """(2, 135) per-feature (a, b) of the linear forecast of ``residual="linear"``: the least-squares
    fit of d_{i+1} = a d_i + b d_{i-1}, with d_i = r_i - r_{i-1} the one-step change, over every
    window of ``reps`` (each (T_k, 135) representations; its first frame left out, whose heading-frame
    step is 0 by definition). ``ridge`` (relative to each feature's mean d^2) keeps a feature that
    never moves at a = b = 0 (it is then copied). Solved in float64, returned in ``reps``' dtype."""
    X1, X2, Y = [], [], []
    for r in reps:
        d = (r[1:, :] - r[:-1, :]).double()[1:]  # the changes after the first frame's
        if len(d) >= 3:
            Y.append(d[2:]), X1.append(d[1:-1]), X2.append(d[:-2])
    if not Y:
        raise ValueError("fit_linear_forecast: no window has the 5 frames a fit needs")
    x1, x2, y = torch.cat(X1), torch.cat(X2), torch.cat(Y)  # (N, 135)
    s11, s12, s22 = (x1 * x1).sum(0), (x1 * x2).sum(0), (x2 * x2).sum(0)
    t1, t2 = (x1 * y).sum(0), (x2 * y).sum(0)
    lam = ridge * (s11 + s22) / 2
    s11, s22 = s11 + lam, s22 + lam
    det = s11 * s22 - s12 * s12
    moves = det > 0  # a feature with no change at all keeps a = b = 0
    det = torch.where(moves, det, torch.ones_like(det))
    a, b = (s22 * t1 - s12 * t2) / det * moves, (s11 * t2 - s12 * t1) / det * moves
    return torch.stack([a, b]).to(reps[0].dtype)


def _rnn(kind: str, inp: int, hidden: int) -> nn.RNNBase:
    return (nn.GRU if kind == "gru" else nn.LSTM)(inp, hidden, batch_first=True)


@register_model
class TwoStreamVRNN(SequenceModel):
    """Cross-conditional two-stream VRNN with alpha-residual (see the module docstring)."""

    config_class = VRNNConfig
    decodes_forecast = True  # forward(..., forecast=True): see lab.train.TrainConfig.path

    def __init__(self, config: VRNNConfig | None = None):
        config = config or VRNNConfig()
        super().__init__(config)
        c = config
        self.noise_dim = c.trans_latent + c.pose_latent
        E = c.trans_embed + c.pose_embed
        self.embed_t = nn.Sequential(nn.Linear(TRANS_DIM, c.trans_embed), Swish())
        self.embed_p = nn.Sequential(nn.Linear(POSE_DIM, c.pose_embed), Swish())
        self.enc_t = _rnn(c.rnn, E, c.trans_hidden)
        self.enc_p = _rnn(c.rnn, E, c.pose_hidden)
        N = (E + (c.pose_embed if c.posterior_sees_change else 0)) if c.posterior_sees_next else 0
        if c.posterior_sees_change:
            self.embed_change = nn.Sequential(nn.Linear(TRANS_DIM + POSE_DIM, c.pose_embed), Swish())
            self.register_buffer("change_scale", torch.ones(TRANS_DIM + POSE_DIM))
        self.post_t = nn.Linear(c.trans_hidden + N, 2 * c.trans_latent)
        self.post_p = nn.Linear(c.pose_hidden + N, 2 * c.pose_latent)
        if c.learned_prior:
            self.prior_t = nn.Linear(c.trans_hidden, 2 * c.trans_latent)
            self.prior_p = nn.Linear(c.pose_hidden, 2 * c.pose_latent)
        Z = self.noise_dim
        D = Z + (E if c.decoder_sees_frame else 0)
        self.dec_in_t = nn.Sequential(nn.Linear(D, c.trans_embed), Swish())
        self.dec_in_p = nn.Sequential(nn.Linear(D, c.pose_embed), Swish())
        self.dec_t = _rnn(c.rnn, c.trans_embed, c.trans_hidden)
        self.dec_p = _rnn(c.rnn, c.pose_embed, c.pose_hidden)
        self.out_t = nn.Sequential(nn.Linear(c.trans_hidden, c.trans_hidden), Swish(), nn.Linear(c.trans_hidden, TRANS_DIM))
        self.out_p = nn.Sequential(nn.Linear(c.pose_hidden, c.pose_hidden), Swish(), nn.Linear(c.pose_hidden, POSE_DIM))
        if c.prior_process == "fitted":  # the N(0, I) prior until fit_prior_process sets them
            for name, value in WHITE.items():
                self.register_buffer(f"z_{name}", torch.full((Z,), value))
        if c.residual in LINEAR_RESIDUALS:  # (a, b) per feature; linear extrapolation (a = 1, b = 0) until fitted
            self.register_buffer("forecast_coef", self._extrapolation_coef())

    def fit_normalization(self, clips: list[Tensor]) -> None:
        """The normalisation statistics (``SequenceModel.fit_normalization``) and, with a fitted
        forecast's residual (``LINEAR_RESIDUALS``), its (a, b) (``fit_linear_forecast``) on the
        features it pulls towards the forecast (0 on the others)."""
        super().fit_normalization(clips)
        if self.config.posterior_sees_change:
            steps = torch.cat([n[1:] - n[:-1] for n in (self.normalize(self.representation(c.to(self.feat_mean)))
                                                        for c in clips) if len(n) > 1]).abs()
            self.change_scale.copy_(steps.mean(0).clamp_min(1e-3))
        if self.config.residual in LINEAR_RESIDUALS:
            coef = fit_linear_forecast([self.representation(c.to(self.feat_mean)) for c in clips])
            self.forecast_coef.copy_(coef * self._forecast_mask().to(coef))

    def representation(self, x: Tensor) -> Tensor:
        r = {"velocity": velocity_repr, "heading": heading_repr}.get(self.config.trans_input, lambda v: v)(x)
        return self._set_height(r, x[..., 2] - lowest_joint_drop(x)) if self.config.height == "lowest_joint" else r

    def _from_repr(self, r_next: Tensor, x_prev: Tensor) -> Tensor:
        if self.config.trans_input == "velocity":
            x = integrate_velocity_repr(r_next, x_prev)
        elif self.config.trans_input == "heading":
            x = integrate_heading_repr(r_next, x_prev)
        else:
            x = r_next
        return self._set_height(x, r_next[..., 2] + lowest_joint_drop(x)) if self.config.height == "lowest_joint" else x

    def _forecast_coef(self, like: Tensor) -> Tensor:
        """(2, 135) in ``like``'s dtype: the (a, b) of the base forecast r + a (r - r_last) +
        b (r_last - r_last2) that the extrapolated residuals pull towards: the fitted
        ``forecast_coef`` (``LINEAR_RESIDUALS``), else the linear extrapolation's."""
        if self.config.residual in LINEAR_RESIDUALS:
            return self.forecast_coef.to(like)
        return self._extrapolation_coef().to(like)

    def _extrapolation_coef(self) -> Tensor:
        """(2, 135) float: the linear extrapolation's (a, b), a = 1 on ``EXTRAPOLATED_FEATURES`` (0
        elsewhere), b = 0."""
        return torch.stack([self._forecast_mask(), torch.zeros(TRANS_DIM + POSE_DIM)])

    def _forecast_mask(self) -> Tensor:
        """(135,) float 0/1: the features pulled towards a forecast (``EXTRAPOLATED_FEATURES``)."""
        mask = torch.zeros(TRANS_DIM + POSE_DIM)
        mask[list(EXTRAPOLATED_FEATURES.get(self.config.residual, ()))] = 1
        return mask

    def _alpha_mask(self, like: Tensor) -> Tensor:
        """(135,) bool: the features that keep the "alpha" form (``ALPHA_FEATURES``)."""
        mask = torch.zeros(like.shape[-1], dtype=torch.bool, device=like.device)
        mask[list(ALPHA_FEATURES[self.config.residual])] = True
        return mask

    @staticmethod
    def _set_height(x: Tensor, z: Tensor) -> Tensor:
        """x (..., 135) with its vertical root feature (index 2) replaced by z (...,)."""
        return torch.cat([x[..., :2], z.unsqueeze(-1), x[..., 3:]], -1)

    # --- teacher forcing ---------------------------------------------------------------
    def forward(self, x: Tensor, eps: Tensor | None = None, from_prior: bool = False,
                forecast: bool = False) -> ModelOutput:
        """x (B, T, 135) canonical features -> ModelOutput with pred (B, T-1, 135) and the two
        streams' posteriors [(mu_t, logvar_t) (B, T-1, trans_latent), (mu_p, logvar_p)]; with
        ``learned_prior`` these are the posteriors in the prior's coordinates, u = (z - mu_p) /
        sigma_p (``relative_posterior``: their KL to N(0, I) is KL(q || p)), and ``extras`` holds
        "q" and "p" as raw (mu, logvar) pairs.

        eps: optional (B, T-1, noise_dim) noise (translation dims first); drawn if None.
        from_prior: draw z = mu + sigma eps from the prior (N(0, I), or the learned one) instead
        of the posterior, as ``step`` does when the posterior sees the next frame.
        forecast: also decode ``predict(x, eps=0)`` (the one-step forecast of
        ``TrainConfig.lambda_forecast``) in the same pass, into ``extras["forecast"]`` (B, T-1,
        135): the encoder runs once and the decoder once on both codes stacked along the
        batch (training's fast path; ``predict`` alone runs the whole model a second time).
        """
        if x.dim() != 3 or x.shape[-1] != TRANS_DIM + POSE_DIM or x.shape[1] < 2:
            raise ValueError(f"TwoStreamVRNN.forward expects (B, T>=2, 135) features, got {tuple(x.shape)}")
        c = self.config
        n_all = self.normalize(self.representation(x))
        n = n_all[:, :-1]  # inputs: frames 1..T-1
        e_t_all, e_p_all = self.embed_t(n_all[..., :TRANS_DIM]), self.embed_p(n_all[..., TRANS_DIM:])
        e_t, e_p = e_t_all[:, :-1], e_p_all[:, :-1]
        h_t, _ = self.enc_t(torch.cat([e_t, e_p], -1))
        h_p, _ = self.enc_p(torch.cat([e_p, e_t], -1))
        prior = [self.prior_t(h_t).chunk(2, dim=-1), self.prior_p(h_p).chunk(2, dim=-1)] if c.learned_prior else None
        if c.posterior_sees_next:  # ... and the frame to predict (and its change)
            ch = [self.embed_change((n_all[:, 1:] - n) / self.change_scale)] if c.posterior_sees_change else []
            h_t = torch.cat([h_t, e_t_all[:, 1:], e_p_all[:, 1:]] + ch, -1)
            h_p = torch.cat([h_p, e_p_all[:, 1:], e_t_all[:, 1:]] + ch, -1)
        post = [self.post_t(h_t).chunk(2, dim=-1), self.post_p(h_p).chunk(2, dim=-1)]
        if eps is None:
            eps = torch.randn(*n.shape[:2], self.noise_dim, device=x.device, dtype=n.dtype)
        z = self._draw_z(post, prior, eps, from_prior)
        x_prev = x[:, :-1]
        if forecast:  # predict's code (eps = 0) stacked under this one: one decoder pass for both
            z = torch.cat([z, self._draw_z(post, prior, torch.zeros_like(eps), c.posterior_sees_next)])
            n, e_t, e_p, x_prev = (torch.cat([v, v]) for v in (n, e_t, e_p, x_prev))
        z_t, z_p = z[..., : c.trans_latent], z[..., c.trans_latent :]
        d_t, d_p = [z_t, z_p], [z_p, z_t]
        if c.decoder_sees_frame:
            d_t, d_p = d_t + [e_t, e_p], d_p + [e_p, e_t]
        g_t, _ = self.dec_t(self.dec_in_t(torch.cat(d_t, -1)))
        g_p, _ = self.dec_p(self.dec_in_p(torch.cat(d_p, -1)))
        f = torch.cat([self.out_t(g_t), self.out_p(g_p)], -1)
        if c.skip:
            f = f + c.skip * n
        if c.residual in EXTRAPOLATED_FEATURES:  # the alpha-residual about a linear forecast
            a, b = self._forecast_coef(n)
            n_last = torch.cat([n[:, :1], n[:, :-1]], 1)  # n_{i-1}, and n_{i-2}: n_0 before the start
            n_last2 = torch.cat([n[:, :1], n_last[:, :-1]], 1)
            n_next = alpha_residual(n + (n - n_last) * a + (n_last - n_last2) * b, f, c.alpha)
            r_next = self.denormalize(n_next)
        elif c.residual != "alpha":  # the alpha-residual on the one-step change ...
            change = n - torch.cat([n[:, :1], n[:, :-1]], 1)
            n_next = n + alpha_residual(change, f, c.alpha)
            if ALPHA_FEATURES[c.residual]:  # ... except these features, pulled as in "alpha"
                n_next = torch.where(self._alpha_mask(n), alpha_residual(n, f, c.alpha), n_next)
            r_next = self.denormalize(n_next)
        else:
            r_next = self.denormalize(alpha_residual(n, f, c.alpha))
        pred = self._from_repr(r_next, x_prev)
        extras = {"forecast": pred[x.shape[0]:]} if forecast else {}
        pred = pred[: x.shape[0]]
        if prior is None:
            return ModelOutput(pred, [tuple(q) for q in post], extras)
        return ModelOutput(pred, [relative_posterior(q, p) for q, p in zip(post, prior)],
                           {"q": [tuple(q) for q in post], "p": [tuple(p) for p in prior]} | extras)

    def _draw_z(self, post, prior, eps: Tensor, from_prior: bool) -> Tensor:
        """z (B, T-1, noise_dim) for ``forward``: mu + sigma eps of the posterior, or of the prior
        if ``from_prior`` (N(0, I): eps itself, or the fitted process driven by eps)."""
        c = self.config
        if from_prior and prior is None:
            return self._prior_process_z(eps) if c.prior_process == "fitted" else eps
        (m_t, v_t), (m_p, v_p) = prior if from_prior else post
        return torch.cat([m_t + torch.exp(0.5 * v_t) * eps[..., : c.trans_latent],
                          m_p + torch.exp(0.5 * v_p) * eps[..., c.trans_latent :]], -1)

    def prior_process_params(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        return self.z_mean, self.z_phi, self.z_gain, self.z_theta

    def _prior_process_z(self, eps: Tensor) -> Tensor:
        """eps (B, T, Z) -> z (B, T, Z) of the fitted process started at its mean (as ``step`` draws it)."""
        return latent_process_sequence(eps, dict(zip(WHITE, self.prior_process_params())))

    @torch.no_grad()
    def fit_prior_process(self, x: Tensor) -> dict[str, Tensor]:
        """Fit the generation prior of ``prior_process="fitted"`` (``lab.models.latent_process``)
        to the posterior's codes of real windows x (B, T, 135) and store it in the model's
        buffers; returns the fitted parameters. ``lab.train.train`` calls it after the last step."""
        if self.config.prior_process != "fitted":
            raise ValueError("fit_prior_process: this model has prior_process="
                             f"{self.config.prior_process!r}; it needs 'fitted'")
        params = fit_latent_process(*self.posterior_codes(x), timescale=self.config.prior_timescale)
        for k, v in params.items():
            getattr(self, f"z_{k}").copy_(v)
        return params

    @torch.no_grad()
    def posterior_codes(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """The posterior's codes of windows x (B, T, 135): its means and variances, each
        (B, T-1, noise_dim) (translation dims first), in eval mode."""
        was_training = self.training
        self.eval()
        out = self(x, eps=torch.zeros(x.shape[0], x.shape[1] - 1, self.noise_dim, dtype=x.dtype, device=x.device))
        self.train(was_training)
        return torch.cat([q[0] for q in out.posteriors], -1), torch.cat([q[1].exp() for q in out.posteriors], -1)

    def with_white_prior(self) -> "TwoStreamVRNN":
        """A copy of this model that draws z ~ N(0, I) afresh every frame (its prior process set
        to ``latent_process.WHITE``): the same weights, generation as trained."""
        if self.config.prior_process != "fitted":
            raise ValueError("with_white_prior: this model has no fitted prior process")
        white = copy.deepcopy(self)
        white.reset_prior_process()
        return white

    @torch.no_grad()
    def reset_prior_process(self) -> None:
        """Set the fitted prior process back to N(0, I) (``latent_process.WHITE``), as before
        ``fit_prior_process``; ``lab.train.train`` trains with it. No-op without a fitted process."""
        if self.config.prior_process == "fitted":
            for k, v in WHITE.items():
                getattr(self, f"z_{k}").fill_(v)

    def predict(self, x: Tensor, eps: Tensor | None = None) -> Tensor:
        """One-step predictions from the past only (see ``SequenceModel.predict``): with
        ``posterior_sees_next`` z is drawn from the prior (eps = zeros: the prior mean), as in ``step``."""
        return self(x, eps=eps, from_prior=self.config.posterior_sees_next).pred

    # --- generation ----------------------------------------------------------------------
    # ``step`` computes exactly one time step of ``forward`` but with the two streams fused into
    # single matmuls: block-diagonal weights (the streams stay independent; the concatenation
    # order of the cross-conditioning becomes a column permutation), and the normalisation
    # folded into the first and last layers (W (r - m)/s = (W/s) r - W m/s; the alpha-residual
    # in normalised units, alpha n + (1-alpha) f, is alpha r + (1-alpha)(s f + m) in raw ones).
    # At batch 1 a step is ~20 small ops instead of ~60, which is what makes a 10-minute
    # rollout (18 000 steps) take seconds. The fused weights are built once per
    # ``init_state`` and travel in the state, so a state always matches the weights it was
    # made with; ``step`` is for generation only (no gradients to the parameters).

    @torch.no_grad()
    def _fused_weights(self) -> dict[str, Tensor]:
        c = self.config
        Et, Ep, Ht, Hp, Zt, Zp = c.trans_embed, c.pose_embed, c.trans_hidden, c.pose_hidden, c.trans_latent, c.pose_latent
        G = 3 if c.rnn == "gru" else 4  # gates, stacked [r, z, n] (GRU) or [i, f, g, o] (LSTM)
        inv_std, mean = 1.0 / self.feat_std, self.feat_mean

        def gates_cat(wt: Tensor, wp: Tensor, block: bool) -> Tensor:
            """Per gate, the translation rows then the pose rows; block-diagonal columns if block."""
            out = []
            for a, b in zip(wt.chunk(G, 0), wp.chunk(G, 0)):
                if block and a.dim() == 2:
                    out.append(torch.block_diag(a, b))
                else:
                    out.append(torch.cat([a, b], 0))
            return torch.cat(out, 0)

        def swap_cols(w: Tensor, first: int) -> Tensor:  # input [other, own] -> [own..] order fix
            return torch.cat([w[:, first:], w[:, :first]], 1)

        W_emb = torch.block_diag(self.embed_t[0].weight, self.embed_p[0].weight)  # (Et+Ep, 135)
        b_emb = torch.cat([self.embed_t[0].bias, self.embed_p[0].bias])
        # encoders: enc_t sees [e_t, e_p] (the fused order), enc_p sees [e_p, e_t]
        enc_ih = gates_cat(self.enc_t.weight_ih_l0, swap_cols(self.enc_p.weight_ih_l0, Ep), block=False)
        enc_hh = gates_cat(self.enc_t.weight_hh_l0, self.enc_p.weight_hh_l0, block=True)
        enc_bih = gates_cat(self.enc_t.bias_ih_l0, self.enc_p.bias_ih_l0, block=False)
        enc_bhh = gates_cat(self.enc_t.bias_hh_l0, self.enc_p.bias_hh_l0, block=False)
        # the heads z is drawn from in generation -> [mu_t, mu_p, logvar_t / 2, logvar_p / 2]: the
        # posterior (the paper), the learned prior, or none (posterior_sees_next alone: N(0, I))
        pt, pp = (self.prior_t, self.prior_p) if c.learned_prior else (self.post_t, self.post_p)
        W_post = torch.cat([torch.block_diag(pt.weight[:Zt, :Ht], pp.weight[:Zp, :Hp]),
                            0.5 * torch.block_diag(pt.weight[Zt:, :Ht], pp.weight[Zp:, :Hp])], 0)
        b_post = torch.cat([pt.bias[:Zt], pp.bias[:Zp], 0.5 * pt.bias[Zt:], 0.5 * pp.bias[Zp:]])
        # decoder inputs: dec_in_t sees [z_t, z_p] (the fused order), dec_in_p sees [z_p, z_t];
        # with decoder_sees_frame they go on with [e_t, e_p] and [e_p, e_t]
        Wp = self.dec_in_p[0].weight
        Wp = torch.cat([swap_cols(Wp[:, :Zt + Zp], Zp), swap_cols(Wp[:, Zt + Zp:], Ep)], 1) if c.decoder_sees_frame \
            else swap_cols(Wp, Zp)
        W_din = torch.cat([self.dec_in_t[0].weight, Wp], 0)
        b_din = torch.cat([self.dec_in_t[0].bias, self.dec_in_p[0].bias])
        dec_ih = gates_cat(self.dec_t.weight_ih_l0, self.dec_p.weight_ih_l0, block=True)
        dec_hh = gates_cat(self.dec_t.weight_hh_l0, self.dec_p.weight_hh_l0, block=True)
        dec_bih = gates_cat(self.dec_t.bias_ih_l0, self.dec_p.bias_ih_l0, block=False)
        dec_bhh = gates_cat(self.dec_t.bias_hh_l0, self.dec_p.bias_hh_l0, block=False)
        W_h = torch.block_diag(self.out_t[0].weight, self.out_p[0].weight)
        b_h = torch.cat([self.out_t[0].bias, self.out_p[0].bias])
        W_o = torch.block_diag(self.out_t[2].weight, self.out_p[2].weight)  # (135, Ht+Hp)
        b_o = torch.cat([self.out_t[2].bias, self.out_p[2].bias])
        assert W_emb.shape == (Et + Ep, TRANS_DIM + POSE_DIM) and W_o.shape[1] == Ht + Hp
        alpha_mask = self._alpha_mask(mean).to(mean.dtype)
        return {
            "W_emb": W_emb * inv_std, "b_emb": b_emb - W_emb @ (mean * inv_std),
            "enc": (enc_ih, enc_hh, enc_bih, enc_bhh), "W_post": W_post, "b_post": b_post,
            "W_din": W_din, "b_din": b_din, "dec": (dec_ih, dec_hh, dec_bih, dec_bhh),
            # the alpha-residual's f in raw units: s f + m where it pulls the feature ("alpha"),
            # the change s f where it continues it ("velocity")
            "W_h": W_h, "b_h": b_h, "W_o": self.feat_std[:, None] * W_o,
            "b_o": self.feat_std * b_o + mean * alpha_mask - c.skip * mean,
            "skip": torch.full_like(mean, c.skip),  # raw f gains skip (r - m): b_o holds the - skip m
            "alpha_mask": alpha_mask, "forecast_coef": self._forecast_coef(mean),
            "xy_mask": torch.zeros_like(mean).index_fill_(0, torch.tensor([0, 1]), 1.0),
        }

    def init_state(self, batch: int, device=None):
        """[encoder state, decoder state, previous frame, fused weights, previous input's
        representation (B, 135) or None (used by ``residual="velocity"``), the fitted prior
        process's last (z, eps), each (B, noise_dim), or None (at its start; ``prior_process``),
        the representation of the input before that, or None (used by ``residual="linear"``)].

        RNN states are zero (B, trans_hidden + pose_hidden), LSTM ones as (h, c); the previous
        frame is None ('no previous frame') or a tuple: (xy,) for ``trans_input="velocity"``,
        (xy, heading, r_next, x_next) for ``"heading"``, with xy (B, 135) holding x, y in its
        first two entries and 0 elsewhere, heading (B, 2) the unit (cos, sin) of the previous
        frame's heading, and the step's output x_next with its representation r_next (reused
        when the next call is fed that same tensor, as in a rollout).
        """
        device = device if device is not None else self.feat_mean.device
        c = self.config
        w = {k: (tuple(t.to(device) for t in v) if isinstance(v, tuple) else v.to(device))
             for k, v in self._fused_weights().items()}

        def zeros():
            z = torch.zeros(batch, c.trans_hidden + c.pose_hidden, device=device, dtype=self.feat_mean.dtype)
            return z if c.rnn == "gru" else (z, z.clone())

        return [zeros(), zeros(), None, w, None, None, None]

    def step(self, x_prev: Tensor, state, eps: Tensor | None = None):
        """x_prev (B, 135) -> x_next (B, 135), new state. eps (B, noise_dim) standard normal.

        Same computation as one time step of ``forward`` (a test checks it; see the comment
        above for the fusing), with the fed-back 6D made orthonormal when ``config.project_6d``.
        """
        c = self.config
        s_enc, s_dec, prev, w, r_last, latent, r_last2 = state
        cell = torch.gru_cell if c.rnn == "gru" else torch.lstm_cell
        xy = x_prev * w["xy_mask"]
        if c.trans_input == "velocity":  # displacement since the previous frame (0 at the first)
            r = x_prev - (xy if prev is None else prev[0])
        elif c.trans_input == "heading":  # ... turned into the previous frame's heading
            h = features_heading(x_prev)
            if prev is not None and prev[3] is x_prev:  # our own last output: its representation is known
                r = prev[2]
            else:
                prev_xy, h_prev = (xy, h) if prev is None else prev[:2]
                r = rotate_features_z(x_prev - prev_xy, h_prev[:, 0], -h_prev[:, 1])
        else:
            r = x_prev
        if c.height == "lowest_joint" and not (c.trans_input == "heading" and prev is not None and prev[3] is x_prev):
            r = self._set_height(r, x_prev[:, 2] - lowest_joint_drop(x_prev))
        e = F.silu(F.linear(r, w["W_emb"], w["b_emb"]))
        if eps is None:
            eps = torch.randn(x_prev.shape[0], self.noise_dim, device=x_prev.device, dtype=x_prev.dtype)
        if c.posterior_sees_next and not c.learned_prior:  # z from N(0, I); the encoder only serves the posterior
            if c.prior_process == "fitted":  # ... or from the fitted process, continued from its last z
                z_prev, e_prev = latent if latent is not None else (self.z_mean.expand_as(eps), torch.zeros_like(eps))
                z = latent_process_step(z_prev, e_prev, eps, *self.prior_process_params())
                latent = (z, eps)
            else:
                z = eps
        else:
            s_enc = cell(e, s_enc, *w["enc"])
            mu, half_lv = F.linear(s_enc if c.rnn == "gru" else s_enc[0], w["W_post"], w["b_post"]).chunk(2, dim=-1)
            z = torch.addcmul(mu, torch.exp(half_lv), eps)
        d = F.silu(F.linear(torch.cat([z, e], -1) if c.decoder_sees_frame else z, w["W_din"], w["b_din"]))
        s_dec = cell(d, s_dec, *w["dec"])
        g = F.silu(F.linear(s_dec if c.rnn == "gru" else s_dec[0], w["W_h"], w["b_h"]))
        out = F.linear(g, w["W_o"], w["b_o"])
        if c.skip:
            out = out + w["skip"] * r
        if c.residual in EXTRAPOLATED_FEATURES:  # alpha (r + a (r - r_last) + b (r_last - r_last2)) + (1-alpha)(s f + m)
            r_last = r if r_last is None else r_last
            r_last2 = r_last if r_last2 is None else r_last2
            a, b = w["forecast_coef"]
            r_next = torch.lerp(out, r + (r - r_last) * a + (r_last - r_last2) * b, c.alpha)
        elif c.residual == "velocity":  # r + alpha (r - r_last) + (1-alpha) s f
            r_next = r + torch.lerp(out, r - (r if r_last is None else r_last), c.alpha)
        elif c.residual != "alpha":  # the same, but alpha r + (1-alpha)(s f + m) for ALPHA_FEATURES
            r_next = torch.where(w["alpha_mask"].bool(), torch.lerp(out, r, c.alpha),
                                 r + torch.lerp(out, r - (r if r_last is None else r_last), c.alpha))
        else:
            r_next = torch.lerp(out, r, c.alpha)  # alpha r + (1-alpha) f
        if c.trans_input == "heading":
            # orthonormalise before turning (the two commute): the projected r_next is then
            # exactly the representation of x_next that the next step would compute
            r_next = self._project(r_next) if c.project_6d else r_next
            x_next = rotate_features_z(r_next, h[:, 0], h[:, 1]) + xy
            if c.height == "lowest_joint":
                x_next = self._set_height(x_next, r_next[:, 2] + lowest_joint_drop(x_next))
            return x_next, [s_enc, s_dec, (xy, h, r_next, x_next), w, r, latent, r_last]
        if c.trans_input == "velocity":
            x_next, prev = r_next + xy, (xy,)  # integrate the displacement
        else:
            x_next = r_next
        if c.project_6d:
            x_next = self._project(x_next)
        if c.height == "lowest_joint":
            x_next = self._set_height(x_next, r_next[:, 2] + lowest_joint_drop(x_next))
        return x_next, [s_enc, s_dec, prev, w, r, latent, r_last]

    @staticmethod
    def _project(x: Tensor) -> Tensor:
        """(B, 135) with every joint's 6D made orthonormal (``normalize_6d``)."""
        B = x.shape[0]
        pose = normalize_6d(x[:, TRANS_DIM:].reshape(B, -1, 6)).reshape(B, -1)
        return torch.cat([x[:, :TRANS_DIM], pose], -1)

    def flops_per_frame(self) -> int:
        """Multiply-adds x 2 of one generation step at batch 1 (Linear and RNN matmuls only)."""
        total = 0
        for m in self.modules():
            if isinstance(m, nn.Linear):
                total += 2 * m.in_features * m.out_features
            elif isinstance(m, nn.RNNBase):
                g = 3 if isinstance(m, nn.GRU) else 4
                total += 2 * g * m.hidden_size * (m.input_size + m.hidden_size)
        return total
