import math

import pytest
import torch

from lab.geometry.rotations import geodesic_angle
from lab.lessons.rotreg import (
    REPRESENTATIONS,
    decode,
    encode,
    max_jump,
    path_codes,
    random_rotations,
    rotation_path,
    train_regressor,
)


@pytest.mark.parametrize("name", list(REPRESENTATIONS))
def test_encode_decode_roundtrip(name):
    R = random_rotations(200, torch.Generator().manual_seed(0))
    code = encode(name, R)
    assert code.shape == (200, REPRESENTATIONS[name])
    assert geodesic_angle(decode(name, code), R).max() < 1e-6


def test_only_6d_is_continuous_along_a_closed_path():
    R = rotation_path(721)
    step = 2 * math.pi / 720
    jumps = {name: max_jump(c)[0] for name, c in path_codes(R).items()}
    # 6D moves by about one path step (|dR| columns change by <= angle step * sqrt(2))
    assert jumps["6d"] < 2 * step
    for name in ("euler", "axis_angle", "quaternion"):
        assert jumps[name] > 1.0, f"{name} should jump somewhere on a full turn"


def test_regressor_trains_and_reports_degrees():
    r = train_regressor("6d", steps=60, n_test=100, progress=False)
    assert len(r.losses) == 60 and r.losses[-1] < r.losses[0]
    assert r.test_errors.shape == (100,) and 0 <= r.mean <= 180 and r.max <= 180
    assert r.test_angles.max() <= 180 + 1e-9
    with pytest.raises(ValueError, match="unknown representation"):
        train_regressor("rodrigues")
