"""Building blocks shared by every sequence model of the lab, and the interface they implement.

``SequenceModel`` is the contract between a model and ``lab.train`` / ``lab.generate``:

- ``model.config``: a dataclass of plain values (ints, floats, strings, bools), so a checkpoint
  can store it with ``dataclasses.asdict`` and rebuild the model from it.
- ``model.forward(x, eps=None) -> ModelOutput``: teacher forcing. ``x`` is (B, T, 135) canonical
  features (``lab.motion.Motion.to_features`` of a canonicalised clip, metres and 6D). The model
  normalises internally with the data statistics held in its buffers ``feat_mean``/``feat_std``
  (set once by ``fit_normalization``). It returns predictions of ``x[:, 1:]`` made from
  ``x[:, :-1]``, shape (B, T-1, 135), in the same raw units as ``x``, and a list with one
  ``(mu, logvar)`` pair (B, T-1, D) per stochastic stream (empty for deterministic models).
- The generation API used by ``lab.generate.rollout``:
  ``noise_dim`` (size of the standard-normal noise a step consumes, 0 if deterministic),
  ``init_state(batch, device)``, ``step(x_prev, state, eps) -> (x_next, state)`` with
  x_prev/x_next (B, 135), and ``warm_up(prefix, eps) -> state`` (default: step through the
  prefix, discarding predictions). ``step`` must be cheap: a 10-minute rollout is 18 000 calls.

Models register themselves in ``lab.models.MODEL_REGISTRY`` (by class name) so
``lab.models.load_checkpoint`` can rebuild any of them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor, nn

from ..geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from ..geometry.skeleton import SMPL22, forward_kinematics, heading_direction
from ..motion import FEATURE_DIM, TRANS_DIM
from ..motion.features import FeatureConfig

__all__ = [
    "ModelOutput",
    "SequenceModel",
    "Swish",
    "mlp",
    "alpha_residual",
    "residual_base",
    "relative_posterior",
    "velocity_repr",
    "heading_repr",
    "integrate_heading_repr",
    "rotate_features_z",
    "features_heading",
    "integrate_velocity_repr",
    "normalize_6d",
    "lowest_joint_drop",
    "MODEL_REGISTRY",
    "register_model",
]


class Swish(nn.SiLU):
    """Swish (Ramachandran et al. 2017), sigma(x) = x * sigmoid(x); the paper's activation.

    Identical to ``nn.SiLU``; the subclass only gives it the paper's name in printed models.
    """


def mlp(sizes: list[int], final_activation: bool = False) -> nn.Sequential:
    """Linear layers with Swish between them: sizes [a, b, c] -> Linear(a,b), Swish, Linear(b,c)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or final_activation:
            layers.append(Swish())
    return nn.Sequential(*layers)


def alpha_residual(x_prev: Tensor, f: Tensor, alpha: float) -> Tensor:
    """The paper's alpha-residual (Sec. 3.2): x_i = alpha * x_{i-1} + (1 - alpha) * f.

    An exponential moving average of the network output ``f``; alpha = 0 gives no residual.
    ``alpha`` is a fixed hyper-parameter, never a learned parameter: learned, it runs to 1 and
    the network stops being trained (the paper's observation).
    """
    if alpha == 0.0:
        return f
    # under mixed precision f comes out of a bfloat16 matmul: the residual is kept in x_prev's dtype
    return torch.lerp(f.to(x_prev.dtype), x_prev, alpha)  # f + alpha (x_prev - f), one fused op


def residual_base(r: Tensor, r_last: Tensor, r_last2: Tensor, coef: Tensor | None) -> Tensor:
    """The alpha-residual's base b = r + a (r - r_last) + b (r_last - r_last2), per feature: the
    point the residual pulls towards the network output from (Sec. 3.2, the base generalised).
    r, r_last, r_last2 (..., 135): the frame and the two before it, in one representation's
    units; ``coef`` (2, 135) holds (a, b). None is a = b = 0, the paper's pull towards the last
    frame: b = r (returned as it is)."""
    if coef is None:
        return r
    a, b = coef
    return r + (r - r_last) * a + (r_last - r_last2) * b


def relative_posterior(q: tuple[Tensor, Tensor], p: tuple[Tensor, Tensor]) -> tuple[Tensor, Tensor]:
    """The posterior q = N(mu_q, exp(lv_q)) in the coordinates of a learned prior p = N(mu_p,
    exp(lv_p)), u = (z - mu_p) / sigma_p: (mu, logvar) = ((mu_q - mu_p) exp(-lv_p / 2), lv_q - lv_p).

    The KL is unchanged by that change of variables, so ``lab.losses.kl``'s KL to N(0, I) of the
    returned pair is KL(q || p): the generic loss needs no second KL formula. Shapes (..., D)."""
    (mq, vq), (mp, vp) = q, p
    return (mq - mp) * torch.exp(-0.5 * vp), vq - vp


def velocity_repr(x: Tensor) -> Tensor:
    """Features (..., T, 135) -> the same with pelvis x, y replaced by their frame-to-frame change.

    r_t = [x_t - x_{t-1}, y_t - y_{t-1}, z_t, pose_t], with the change set to 0 at t = 0 (a
    rollout seeded from one frame does not know its velocity either, so training sees the same).
    Why: a perpetual rollout wanders arbitrarily far from the origin; an RNN fed absolute x, y
    would leave its training range within seconds, while velocities and the height stay in it.
    """
    d = torch.zeros_like(x[..., :2])
    d[..., 1:, :] = x[..., 1:, :2] - x[..., :-1, :2]
    return torch.cat([d, x[..., 2:]], dim=-1)


def integrate_velocity_repr(r_next: Tensor, x_prev: Tensor) -> Tensor:
    """One step back from the velocity representation: x_next = r_next with x, y += x_prev's."""
    return torch.cat([x_prev[..., :2] + r_next[..., :2], r_next[..., 2:]], dim=-1)


def rotate_features_z(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Turn (..., 135) features about the vertical axis by the angle whose cosine and sine are
    ``cos``, ``sin`` (broadcast against x[..., 0]): the pelvis x, y and the root orientation's
    two 6D columns turn, z and the local joint rotations do not."""
    head = x[..., :9].unflatten(-1, (3, 3))  # pelvis, column 1, column 2: (..., 3, xyz)
    R_t = torch.stack([cos, sin, -sin, cos], -1).unflatten(-1, (2, 2))  # Rz(angle) transposed, (..., 2, 2)
    xy = head[..., :2] @ R_t  # one small matmul instead of 12 elementwise ops (generation speed)
    return torch.cat([torch.cat([xy, head[..., 2:]], -1).flatten(-2), x[..., 9:]], -1)


def features_heading(x: Tensor) -> Tensor:
    """(..., 135) features -> (..., 2) unit heading (cos psi, sin psi) of the root, from its 6D
    columns a = R e_x and b = R e_y (facing R e_z = a x b); ``lab.geometry.skeleton.heading_direction``."""
    a, b = x[..., 3:6], x[..., 6:9]
    return heading_direction(a, torch.linalg.cross(a, b, dim=-1))


def heading_repr(x: Tensor) -> Tensor:
    """Features (..., T, 135) -> the root's motion in the body's own frame of the previous frame.

    With psi_{t-1} the previous frame's heading (``features_heading``; psi_{-1} = psi_0):
    r_t = [Rz(-psi_{t-1}) (p_t - p_{t-1})_xy, z_t, 6D(Rz(-psi_{t-1}) R_t), local joints_t]
    (displacement 0 at t = 0). Why: walking forward is then the same few numbers whichever way
    the body faces -- forward/sideways step and the heading *change* sit in the root's
    columns -- while with world-frame ``velocity_repr`` the network must rotate every step by
    the current heading (a product it learns poorly), and an alpha-residual pulling the world
    velocity and root orientation towards their data mean (zero over all headings) slows the
    walk and tips the root over.
    """
    v = velocity_repr(x)
    h = features_heading(x)
    h_prev = torch.cat([h[..., :1, :], h[..., :-1, :]], dim=-2)
    return rotate_features_z(v, h_prev[..., 0], -h_prev[..., 1])


def integrate_heading_repr(r_next: Tensor, x_prev: Tensor) -> Tensor:
    """One step back from ``heading_repr``: turn r_next by x_prev's heading, then add x_prev's x, y."""
    h = features_heading(x_prev)
    return integrate_velocity_repr(rotate_features_z(r_next, h[..., 0], h[..., 1]), x_prev)


def lowest_joint_drop(x: Tensor) -> Tensor:
    """Features (..., 135) -> (...,) d = z_pelvis - min_j z_j >= 0 (m): how far the body's lowest
    joint hangs below its pelvis, by forward kinematics (``lab.geometry.skeleton.forward_kinematics``,
    SMPL22 rest offsets) of the frame's joint rotations. A turn about Z changes no height, so
    world-frame and heading-frame features give the same d.
    """
    R = rot6d_to_matrix(x[..., TRANS_DIM:].unflatten(-1, (-1, 6)))  # (..., 22, 3, 3)
    z = forward_kinematics(SMPL22, R, torch.zeros(*x.shape[:-1], 3, dtype=x.dtype, device=x.device))[..., 2]
    return -z.amin(-1)


def normalize_6d(r6: Tensor, eps: float = 1e-8) -> Tensor:
    """Make 6D rotations (..., 6) exactly orthonormal (Gram-Schmidt, then back to 6D).

    Same as ``matrix_to_rot6d(rot6d_to_matrix(r6))`` without building the third column.
    """
    a = torch.nn.functional.normalize(r6[..., :3], dim=-1, eps=eps)  # a / max(|a|, eps)
    b = r6[..., 3:]
    b = torch.nn.functional.normalize(b - (a * b).sum(-1, keepdim=True) * a, dim=-1, eps=eps)
    return torch.cat([a, b], dim=-1)


@dataclass
class ModelOutput:
    """What ``SequenceModel.forward`` returns.

    pred:       (B, T-1, 135) predictions of x[:, 1:] in raw feature units (metres, 6D).
    posteriors: one (mu, logvar) pair per stochastic stream, each (B, T-1, D_stream);
                empty for deterministic models (then the KL term is 0).
    extras:     anything else a model wants to report (not used by the generic loss).
    """

    pred: Tensor
    posteriors: list[tuple[Tensor, Tensor]] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict)


class SequenceModel(nn.Module):
    """Base class of the lab's autoregressive motion models (see the module docstring).

    Subclasses set ``config_class`` (a dataclass inheriting ``lab.motion.features.FeatureConfig``,
    the representation choices the model trains and rolls out with), call ``super().__init__(config)``, and
    implement ``forward``, ``init_state`` and ``step``. The normalisation buffers
    ``feat_mean``/``feat_std`` (135,) are statistics of ``self.representation(x)``, which by
    default is ``x`` itself; a model that works on another representation (e.g. velocities,
    ``velocity_repr``) overrides ``representation``.
    """

    config_class: type = object
    noise_dim: int = 0
    std_floor: float = 1e-2  # features that barely vary (e.g. locked joints) must not blow up

    def __init__(self, config):
        super().__init__()
        if not dataclasses.is_dataclass(config):
            raise TypeError(f"{type(self).__name__} needs a dataclass config, got {type(config).__name__}")
        if not isinstance(config, FeatureConfig):  # training and rollout read its representation choices
            raise TypeError(f"{type(self).__name__}'s config {type(config).__name__} must inherit "
                            f"lab.motion.features.FeatureConfig (floor_height, rotate_z)")
        self.config = config
        self.register_buffer("feat_mean", torch.zeros(FEATURE_DIM))
        self.register_buffer("feat_std", torch.ones(FEATURE_DIM))

    # --- normalisation ----------------------------------------------------------------
    def representation(self, x: Tensor) -> Tensor:
        """(..., T, 135) features -> the (..., T, 135) representation the network normalises."""
        return x

    @torch.no_grad()
    def fit_normalization(self, clips: list[Tensor]) -> None:
        """Set feat_mean/feat_std from training clips, each (T_k, 135) canonical features."""
        if not clips:
            raise ValueError("fit_normalization needs at least one clip")
        r = torch.cat([self.representation(c.to(self.feat_mean)) for c in clips], dim=0)
        self.feat_mean.copy_(r.mean(0))
        self.feat_std.copy_(r.std(0).clamp_min(self.std_floor))

    def normalize(self, r: Tensor) -> Tensor:
        return (r - self.feat_mean) / self.feat_std

    def denormalize(self, n: Tensor) -> Tensor:
        return n * self.feat_std + self.feat_mean

    @torch.no_grad()
    def conform_seed(self, x: Tensor) -> Tensor:
        """(..., 135) model-space seed features -> the same pose with every joint whose rotation
        the training data held fixed given its training rotation, and its children turned back
        so that every other bone keeps its world orientation:

            R'_j = R(normalize_6d(feat_mean_j))   for a joint j in 1..21 whose six features all
                                                  have feat_std <= std_floor,
            R'_c = R'_j^T R_j R_c                 for each child c of such a joint (parents
                                                  first, so a chain of them composes),

        every other feature unchanged, bit for bit (pelvis position, root orientation, the
        other joints). Only the fixed bones themselves turn, so the joints below them move (a
        collar's turn moves the shoulder a few cm) while the arms keep pointing where they did.

        Why: a retarget that does not drive a joint leaves it fixed (the CMU corpus's collars,
        toes and spine2 never move), so the network never learned to read those features; a seed
        from another source that holds them elsewhere (DeepMimic's collars are identity, tens
        of standard deviations from the corpus's) is far outside its training data, and the
        step extrapolates that into nonsense (the body launching metres in its first second).
        The local joints' features are the same in every ``representation``, so this can act on
        ``x``. A model whose normalisation was never fitted (``feat_std`` all 1) is unchanged.
        """
        fixed = (self.feat_std[9:] <= self.std_floor).unflatten(0, (-1, 6)).all(-1).tolist()  # joints 1..21
        fixed = [j for j, f in enumerate(fixed, start=1) if f]
        if not fixed:
            return x
        out = x.clone()
        r6 = out[..., TRANS_DIM:].unflatten(-1, (-1, 6))  # (..., 22, 6), a view into out
        R = rot6d_to_matrix(r6)
        train = rot6d_to_matrix(normalize_6d(self.feat_mean[TRANS_DIM:].unflatten(0, (-1, 6)))).to(x)  # (22, 3, 3)
        touched: set[int] = set()
        for j in fixed:  # increasing index: SMPL22's parents come before their children
            turn = train[j].transpose(-1, -2) @ R[..., j, :, :]  # R'_j^T R_j
            R[..., j, :, :] = train[j]
            for c in SMPL22.children(j):
                R[..., c, :, :] = turn @ R[..., c, :, :]
            touched.update([j, *SMPL22.children(j)])
        for j in sorted(touched):
            r6[..., j, :] = matrix_to_rot6d(R[..., j, :, :])
        return out

    # --- interface --------------------------------------------------------------------
    def forward(self, x: Tensor, eps: Tensor | None = None) -> ModelOutput:  # pragma: no cover
        raise NotImplementedError

    def predict(self, x: Tensor, eps: Tensor | None = None) -> Tensor:
        """One-step predictions of x[:, 1:] from x[:, :-1], (B, T-1, 135), made as the generator
        makes them: from the past only. Default ``self(x, eps).pred`` (a posterior that sees only
        the past); a model whose posterior also sees the frame it predicts overrides this to
        draw z from its prior instead. ``eps``: (B, T-1, noise_dim), zeros for the mean."""
        return self(x, eps=eps).pred

    def init_state(self, batch: int, device: torch.device | str | None = None) -> Any:  # pragma: no cover
        raise NotImplementedError

    def step(self, x_prev: Tensor, state: Any, eps: Tensor | None = None) -> tuple[Tensor, Any]:  # pragma: no cover
        """One generation step: (B, 135) frame -> (B, 135) next frame, new state.

        ``eps`` is (B, noise_dim) standard-normal noise (None only for deterministic models).
        """
        raise NotImplementedError

    def warm_up(self, prefix: Tensor, eps: Tensor | None = None) -> Any:
        """Run the model over a given prefix (B, P, 135) so that the returned state is ready
        for ``step(prefix[:, -1], state, ...)``, which predicts frame P+1.

        Default: step teacher-forced through frames 1..P-1, discarding the predictions.
        ``eps``: (P-1, B, noise_dim) noise for those steps, or None (drawn from the global RNG
        only if the model is stochastic; ``rollout`` always passes it).
        """
        B, P = prefix.shape[:2]
        state = self.init_state(B, prefix.device)
        for t in range(P - 1):
            e = eps[t] if eps is not None else (
                torch.randn(B, self.noise_dim, device=prefix.device) if self.noise_dim else None
            )
            _, state = self.step(prefix[:, t], state, e)
        return state

    # --- helpers ----------------------------------------------------------------------
    @staticmethod
    def split(x: Tensor) -> tuple[Tensor, Tensor]:
        """(..., 135) -> translation (..., 3), pose (..., 132)."""
        return x[..., :TRANS_DIM], x[..., TRANS_DIM:]

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


# Registry of model classes by name, so a checkpoint can name its class and
# ``lab.models.load_checkpoint`` can rebuild it. Re-exported as ``lab.models.MODEL_REGISTRY``.
MODEL_REGISTRY: dict[str, type[SequenceModel]] = {}


def register_model(cls: type[SequenceModel]) -> type[SequenceModel]:
    """Class decorator: ``@register_model class MyModel(SequenceModel): ...``."""
    if not (isinstance(cls, type) and issubclass(cls, SequenceModel)):
        raise TypeError(f"register_model expects a SequenceModel subclass, got {cls!r}")
    if not dataclasses.is_dataclass(cls.config_class):
        raise TypeError(f"{cls.__name__}.config_class must be a dataclass")
    if not issubclass(cls.config_class, FeatureConfig):
        raise TypeError(f"{cls.__name__}.config_class must inherit lab.motion.features.FeatureConfig "
                        f"(floor_height, rotate_z: the model's representation choices)")
    MODEL_REGISTRY[cls.__name__] = cls
    return cls
