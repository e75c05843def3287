"""Which rotation representation should a network output? A small experiment (notebook 01).

Zhou et al. (CVPR 2019) show that every representation of SO(3) in 4 or fewer real numbers
(Euler angles, axis-angle, unit quaternions) is *discontinuous* somewhere: some pair of
nearby rotations gets far-apart codes. A network (a continuous function) cannot fit such a
target near the jump, so its worst-case error stays large. The 6D representation (first two
columns of R, Gram-Schmidt back) is continuous.

Here:
- ``encode``/``decode`` turn rotations into each representation and raw network outputs back;
- ``path_codes`` and ``max_jump`` measure the discontinuity along a smooth path of rotations;
- ``train_regressor`` fits a small MLP that maps a rotated point cloud to its rotation,
  with the same matrix-space loss for every representation, and reports test errors in degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from ..geometry.rotations import (
    axis_angle_to_matrix,
    euler_to_matrix,
    geodesic_angle,
    matrix_to_axis_angle,
    matrix_to_euler,
    matrix_to_quat,
    matrix_to_rot6d,
    quat_to_matrix,
    rot6d_to_matrix,
)

__all__ = ["REPRESENTATIONS", "encode", "decode", "random_rotations", "rotation_path", "path_codes",
           "max_jump", "RegressionResult", "train_regressor", "run_experiment"]

# name -> number of network outputs
REPRESENTATIONS: dict[str, int] = {"euler": 3, "axis_angle": 3, "quaternion": 4, "6d": 6}


def _check(name: str) -> None:
    if name not in REPRESENTATIONS:
        raise ValueError(f"unknown representation {name!r}; choose from {', '.join(REPRESENTATIONS)}")


def encode(name: str, R: Tensor) -> Tensor:
    """Rotations (..., 3, 3) -> codes (..., d) with the library's canonical choices
    (Euler XYZ, axis-angle with angle in [0, π], quaternion w,x,y,z with w >= 0, 6D columns)."""
    _check(name)
    if name == "euler":
        return matrix_to_euler(R, "XYZ")
    if name == "axis_angle":
        return matrix_to_axis_angle(R)
    if name == "quaternion":
        return matrix_to_quat(R)
    return matrix_to_rot6d(R)


def decode(name: str, out: Tensor) -> Tensor:
    """Raw network outputs (..., d) -> rotations (..., 3, 3); differentiable."""
    _check(name)
    if name == "euler":
        return euler_to_matrix(out, "XYZ")
    if name == "axis_angle":
        return axis_angle_to_matrix(out)
    if name == "quaternion":
        return quat_to_matrix(out)  # normalises
    return rot6d_to_matrix(out)


def random_rotations(n: int, generator: torch.Generator | None = None, dtype=torch.float64) -> Tensor:
    """(n, 3, 3) rotations uniform on SO(3) (normalised Gaussian quaternions)."""
    q = torch.randn(n, 4, generator=generator, dtype=dtype)
    return quat_to_matrix(q)


def rotation_path(n: int = 721, axis=(1.0, 2.0, 3.0), turns: float = 1.0, dtype=torch.float64) -> Tensor:
    """(n, 3, 3) rotations by angle 0 .. 2π·turns about a fixed ``axis``: a smooth closed loop."""
    a = torch.tensor(axis, dtype=dtype)
    a = a / a.norm()
    angles = torch.linspace(0.0, 2 * math.pi * turns, n, dtype=dtype)
    return axis_angle_to_matrix(angles[:, None] * a)


def path_codes(R: Tensor, names: Sequence[str] = tuple(REPRESENTATIONS)) -> dict[str, Tensor]:
    """Codes (n, d) of each representation along a path of rotations (n, 3, 3)."""
    return {name: encode(name, R) for name in names}


def max_jump(codes: Tensor) -> tuple[float, int]:
    """Largest step |c_{i+1} − c_i| along a path of codes (n, d), and the step index."""
    steps = (codes[1:] - codes[:-1]).norm(dim=-1)
    i = int(steps.argmax())
    return float(steps[i]), i


class _MLP(nn.Module):
    def __init__(self, d_in: int, d_out: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                 nn.Linear(hidden, d_out))

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


@dataclass
class RegressionResult:
    """One trained regressor. Errors are geodesic angles in degrees on the test rotations."""

    name: str
    losses: list[float]
    test_angles: Tensor  # (n_test,) true rotation angles, degrees
    test_errors: Tensor  # (n_test,) error of the prediction, degrees
    extra: dict = field(default_factory=dict)

    @property
    def mean(self) -> float:
        return float(self.test_errors.mean())

    @property
    def median(self) -> float:
        return float(self.test_errors.median())

    @property
    def max(self) -> float:
        return float(self.test_errors.max())


def train_regressor(name: str, steps: int = 600, batch: int = 256, hidden: int = 128, n_points: int = 8,
                    n_test: int = 2000, lr: float = 2e-3, seed: int = 0, progress: bool = True) -> RegressionResult:
    """Train an MLP: rotated point cloud (n_points × 3) -> rotation, output in ``name``.

    A fixed random point cloud P (n_points, 3) is rotated by a random R; the net sees the
    rotated points (flattened) and outputs ``REPRESENTATIONS[name]`` numbers, decoded to a
    matrix and compared with ``|R_pred − R|²`` (the same loss for every representation, as in
    Zhou et al.). float64, seeded, one thread: the printed numbers are reproducible.
    """
    _check(name)
    g = torch.Generator().manual_seed(seed)
    P = torch.randn(n_points, 3, generator=g, dtype=torch.float64)  # same cloud for every run
    torch.manual_seed(seed)
    net = _MLP(3 * n_points, REPRESENTATIONS[name], hidden).double()
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    data_g = torch.Generator().manual_seed(seed + 1)

    def inputs(R: Tensor) -> Tensor:
        return (R @ P.T).transpose(-1, -2).reshape(len(R), -1)  # rows R p_k, flattened

    losses = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a fixed reduction order: same numbers on every run
    try:
        for _ in tqdm(range(steps), desc=name, disable=not progress, leave=False):
            R = random_rotations(batch, data_g)
            loss = ((decode(name, net(inputs(R))) - R) ** 2).sum((-1, -2)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
        with torch.no_grad():
            R = random_rotations(n_test, torch.Generator().manual_seed(seed + 2))
            err = geodesic_angle(decode(name, net(inputs(R))), R)
            angle = geodesic_angle(torch.eye(3, dtype=R.dtype).expand_as(R), R)
    finally:
        torch.set_num_threads(threads)
    return RegressionResult(name, losses, torch.rad2deg(angle), torch.rad2deg(err))


def run_experiment(names: Sequence[str] = tuple(REPRESENTATIONS), **kwargs) -> dict[str, RegressionResult]:
    """``train_regressor`` for each representation with the same data, seed and budget."""
    return {name: train_regressor(name, **kwargs) for name in names}
