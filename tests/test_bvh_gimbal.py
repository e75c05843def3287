"""save_bvh at gimbal lock: ZXY's middle angle is X, so a joint turned 90° about its X axis with
other non-zero angles around it is where the writer's matrix -> Euler conversion is tested.
(The existing test in test_bvh.py covers the lock with the other two angles at zero.)"""

import math
from dataclasses import replace

import torch

from lab.data import load_sample
from lab.geometry.rotations import axis_angle_to_matrix, euler_to_matrix, geodesic_angle
from lab.geometry.skeleton import SMPL22
from lab.io import load_bvh, save_bvh


def aa(x, y, z):
    """float32, like every Motion: the product below is then orthonormal only to ~1e-7."""
    return axis_angle_to_matrix(torch.tensor([x, y, z], dtype=torch.float32))


def round_trip(tmp_path, rot):
    """Write the walk clip's first len(rot) frames with ``rot`` (T, 22, 3, 3) as float32 and read
    them back: (max rotation error in degrees, max joint position error in metres)."""
    m = load_sample("walk")[: len(rot)]
    m = replace(m, rot=rot.float())
    back = load_bvh(save_bvh(m, tmp_path / "g.bvh"))
    deg = torch.rad2deg(geodesic_angle(back.rot.double(), m.rot.double())).max().item()
    return deg, (back.joint_positions() - m.joint_positions()).norm(dim=-1).max().item()


def test_the_reported_left_elbow(tmp_path):
    m = load_sample("walk")[:2]
    rot = m.rot.clone()
    rot[:, SMPL22.index("left_elbow")] = aa(0, 0, math.pi / 6) @ aa(math.pi / 2, 0, 0) @ aa(0, 0.698, 0)
    deg, metres = round_trip(tmp_path, rot)
    assert deg < 0.01, f"max error {deg:.3g}° (was 70° before the fix)"
    assert metres < 1e-4, f"max joint error {metres * 100:.3g} cm (the wrist was 28.7 cm off)"


def test_random_outer_angles_with_the_middle_at_and_near_90_degrees(tmp_path):
    g = torch.Generator().manual_seed(0)
    T = 30  # the walk clip has 39 frames
    angles = (torch.rand(T, 22, 3, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    side = torch.where(torch.rand(T, 22, generator=g) < 0.5, -1.0, 1.0).double()
    near = 10 ** (-8 + 6 * torch.rand(T, 22, generator=g, dtype=torch.float64))  # 1e-8 .. 1e-2 rad off
    angles[..., 1] = side * (math.pi / 2 - torch.where(torch.arange(T)[:, None] % 2 == 0, 0.0, near))
    deg, metres = round_trip(tmp_path, euler_to_matrix(angles.float(), "ZXY"))
    assert deg < 0.01, f"max error {deg:.3g}° over {T * 22} joint rotations at/near the lock"
    assert metres < 1e-4
