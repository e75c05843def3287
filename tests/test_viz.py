import time

import ipywidgets
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402

from lab.motion import Motion  # noqa: E402
from lab.viz import (  # noqa: E402
    GENERATED_RED,
    GIVEN_GREY,
    MotionPlayer,
    plot_frame_axes,
    plot_frames,
    plot_gait_strip,
    plot_trajectory,
    save_gif,
)
from lab.viz.colors import LEFT_BLUE, MIDDLE_BLACK, RIGHT_RED  # noqa: E402
from lab.viz.plots import gait_strip_frames  # noqa: E402
from tests.test_canonical import random_motion  # noqa: E402

BONES = 21


def test_player_is_a_widget_showing_the_right_frame():
    m = random_motion(T=50)
    p = MotionPlayer(m)
    assert isinstance(p, ipywidgets.VBox)
    assert p.num_frames == 50 and p.slider.max == 49 and p.play_widget.max == 49
    pos = p.positions[0]
    assert pos.dtype == np.float32 and pos.shape == (50, 22, 3)
    assert np.allclose(pos, m.joint_positions().numpy(), atol=1e-6)  # one motion: not shifted
    p.frame = 17
    assert p.frame == 17
    assert np.allclose(p._joint_attr[0].array, pos[17])
    segs = p._bone_attr[0].positions
    assert segs.shape == (BONES, 2, 3)
    parent, child = m.skeleton.bones()[4]
    assert np.allclose(segs[4], pos[17][[parent, child]])
    with pytest.raises(IndexError, match="out of range"):
        p.frame = 50


def test_player_plays_at_the_motion_fps_and_speed():
    m = random_motion(T=30)
    m.fps = 25.0
    p = MotionPlayer(m)
    assert p.play_widget.interval == 40  # 1000 ms / 25 fps
    p.speed.value = 2.0
    assert p.play_widget.interval == 20
    p.play()
    assert p.play_widget.playing
    p.pause()
    assert not p.play_widget.playing


def test_different_fps_are_shown_at_the_same_time():
    a = random_motion(T=31)  # 30 fps, 1 s
    b = Motion(a.trans[::2].clone(), a.rot[::2].clone(), fps=15.0, name="half rate")
    p = MotionPlayer([a, b], arrangement="true")
    assert p.num_frames == 31
    p.frame = 20
    assert np.allclose(p._joint_attr[1].array, p.positions[1][10])


def test_side_by_side_motions_do_not_overlap_and_true_positions_are_kept():
    a, b = random_motion(seed=1), random_motion(seed=2)
    p = MotionPlayer([a, b, a])
    for left, right in zip(p.positions, p.positions[1:]):
        assert left[..., 0].max() < right[..., 0].min()
    # only X is shifted
    assert np.allclose(p.positions[1][..., 1:], b.joint_positions().numpy()[..., 1:], atol=1e-6)
    fixed = MotionPlayer([a, b], spacing=2.0)
    assert np.isclose(fixed.positions[1][0, 0, 0] - fixed.positions[0][0, 0, 0], 2.0)
    true = MotionPlayer([a, b], arrangement="true")
    assert np.allclose(true.positions[1], b.joint_positions().numpy(), atol=1e-6)


def test_given_frames_paint_grey_then_red():
    m = random_motion(T=40)
    p = MotionPlayer([m, m], given_frames=[None, 10], colors=["#00ff00", "#0000ff"])
    bone_mat, joint_mat = p._mats[1]
    p.frame = 9
    assert bone_mat.color == GIVEN_GREY and joint_mat.color == GIVEN_GREY
    assert p._mats[0][0].color == "#00ff00"  # no given_frames: its own colour
    p.frame = 10
    assert bone_mat.color == GENERATED_RED and joint_mat.color == GENERATED_RED
    p.frame = 0
    assert bone_mat.color == GIVEN_GREY
    # an int applies to every motion
    q = MotionPlayer([m, m], given_frames=5)
    assert q.given == [5, 5]


def test_legend_states_the_colour_key_once():
    m = random_motion(T=40)
    one = MotionPlayer([m, m, m], labels=["a", "b", "c"], given_frames=1)._legend.value
    assert one.count("grey: given") == 1 and "(grey: given, first 1 frame; red: generated)" in one
    mixed = MotionPlayer([m, m], labels=["a", "b"], given_frames=[1, 5])._legend.value
    assert "a (first 1 given)" in mixed and "b (first 5 given)" in mixed and mixed.count("grey: given") == 1
    assert "grey" not in MotionPlayer([m], labels=["a"])._legend.value


def test_bad_player_input():
    m = random_motion(T=10)
    with pytest.raises(TypeError, match="Motion"):
        MotionPlayer([])
    with pytest.raises(ValueError, match="labels"):
        MotionPlayer([m, m], labels=["one"])
    with pytest.raises(ValueError, match="arrangement"):
        MotionPlayer(m, arrangement="stacked")
    with pytest.raises(ValueError, match="one entry per motion"):
        MotionPlayer([m, m], given_frames=[3])
    with pytest.raises(ValueError, match="non-negative"):
        MotionPlayer(m, given_frames=-1)
    with pytest.raises(ValueError, match="at least one frame"):
        MotionPlayer(m[0:0])


def _bytes_sent(monkeypatch):
    """Count the bytes every widget sends to the front end (state + binary buffers)."""
    sent = []
    orig = ipywidgets.Widget._send

    def spy(self, msg, buffers=None):
        sent.append(len(str(msg)) + sum(memoryview(b).nbytes for b in (buffers or [])))
        return orig(self, msg, buffers)

    monkeypatch.setattr(ipywidgets.Widget, "_send", spy)
    return sent


def test_ten_minute_motion_streams_small_frames(monkeypatch):
    T = 10 * 60 * 30  # ten minutes at 30 fps
    g = torch.Generator().manual_seed(0)
    base = random_motion(T=300)
    idx = torch.arange(T) % 300
    trans = base.trans[idx] + torch.linspace(0, 50, T)[:, None] * torch.tensor([1.0, 0.0, 0.0])
    long = Motion(trans, base.rot[idx] + 0 * torch.rand(1, generator=g), fps=30.0, name="10 min")
    t0 = time.perf_counter()
    p = MotionPlayer(long)
    build_s = time.perf_counter() - t0
    assert build_s < 20, f"building the player for a 10-minute clip took {build_s:.1f} s"
    assert p.num_frames == T
    sent = _bytes_sent(monkeypatch)
    t0 = time.perf_counter()
    for f in range(1000, 1100):
        p.frame = f
    per_frame = (time.perf_counter() - t0) / 100
    assert per_frame < 0.02, f"one frame update took {per_frame * 1e3:.1f} ms"
    # each frame sends about one pose, never the clip (a clip is T*22*3*4 = 4.75 MB)
    assert len(sent) >= 100
    assert max(sent) < 20_000, f"a frame update sent {max(sent)} bytes"
    # the trail is subsampled, so even building does not ship every frame twice
    trail = [o for o in p.scene.children if type(o).__name__ == "Line"][0]
    assert trail.geometry.attributes["position"].array.shape[0] <= 4000


def test_plot_frames_and_trajectory_draw_what_they_say():
    m = random_motion(T=30)
    ax = plot_frames(m, frames=[0, 10, 20])
    # one line per bone per figure (+ the ground line)
    assert len(ax.lines) == 3 * BONES + 1
    assert len(ax.collections) == 3  # joints
    plt.close(ax.figure)
    ax = plot_frames(m, frames=4, given_frames=11)  # frames 0, 10, 19, 29
    colors = [matplotlib.colors.to_hex(line.get_color()) for line in ax.lines[:-1]]
    assert colors[: 2 * BONES] == [GIVEN_GREY] * (2 * BONES)
    assert colors[2 * BONES:] == [GENERATED_RED] * (2 * BONES)
    plt.close(ax.figure)
    with pytest.raises(IndexError, match="out of range"):
        plot_frames(m, frames=[0, 30])
    with pytest.raises(ValueError, match="plane"):
        plot_frames(m, plane="xy")

    ax = plot_trajectory([m, random_motion(seed=3)], labels=["a", "b"])
    path = ax.lines[0].get_xydata()
    assert np.allclose(path, m.trans[:, :2].numpy(), atol=1e-6)
    plt.close(ax.figure)
    ax = plot_trajectory(m, given_frames=10)
    assert matplotlib.colors.to_hex(ax.lines[0].get_color()) == GIVEN_GREY
    assert len(ax.lines[0].get_xydata()) == 11 and len(ax.lines[1].get_xydata()) == 20
    plt.close(ax.figure)

    _, ax = plt.subplots()
    plot_frame_axes(ax, torch.eye(3), torch.zeros(3), plane="xy")
    assert [t.get_text() for t in ax.texts if t.get_text()] == ["X", "Y"]  # Z points out of the top view
    plt.close("all")




def test_gait_strip_shows_the_gait_from_the_side_with_the_travel_and_the_sides():
    """A real walk: a figure every 0.2 s, left limbs blue and right red, the pelvis's travel in the
    title; the legs change pose from figure to figure. The same walk as a glide (its pelvis path
    under one still pose) has the same travel and one leg pose throughout. Turning the walk about
    Z leaves the strip as it was: the view follows the body's heading."""
    from lab.data import load_corpus
    from lab.eval.realism import glide
    from lab.geometry.skeleton import SMPL22
    from lab.motion.canonical import CanonicalFrame

    walk = next(m for m in load_corpus("val") if m.name == "15_01")  # walk/wander, 30 fps
    frames = gait_strip_frames(walk, 30, 2.2, 0.2)
    assert frames == list(range(30, 97, 6))
    ax = plot_gait_strip(walk, start=30)
    n = len(frames)
    assert len(ax.lines) == n * BONES + 1  # the bones of every figure and the floor line
    side = [LEFT_BLUE if s.startswith("left") else RIGHT_RED if s.startswith("right") else MIDDLE_BLACK
            for s in SMPL22.names]
    want = [side[b] for _, b in SMPL22.bones()] * n
    assert [matplotlib.colors.to_hex(line.get_color()) for line in ax.lines[:-1]] == want
    travel = float(np.linalg.norm(walk.trans[frames[-1], :2] - walk.trans[frames[0], :2]))
    assert f"pelvis travels {travel:.2f} m in 2.2 s" in ax.get_title() and travel > 1.0
    bones = np.array([line.get_xydata() for line in ax.lines[:-1]]).reshape(n, BONES, 2, 2)
    legs = [b for b, (_, child) in enumerate(SMPL22.bones()) if SMPL22.names[child].endswith(("knee", "ankle"))]
    rel = bones[:, legs] - bones[:, legs].mean(axis=(1, 2), keepdims=True)  # each figure's legs, centred
    assert np.abs(rel - rel[:1]).max() > 0.25  # the legs swing
    x_pelvis = bones[:, 0, 0, 0] - 0.6 * np.arange(n)  # the pelvis end of the first bone, spacing removed
    assert np.all(np.diff(x_pelvis) > 0) and x_pelvis[-1] - x_pelvis[0] == pytest.approx(travel, abs=0.1)
    plt.close(ax.figure)

    ax = plot_gait_strip(glide(walk), start=30)
    assert f"pelvis travels {travel:.2f} m" in ax.get_title()
    g = np.array([line.get_xydata() for line in ax.lines[:-1]]).reshape(n, BONES, 2, 2)
    rel_g = g[:, legs] - g[:, legs].mean(axis=(1, 2), keepdims=True)
    assert np.abs(rel_g - rel_g[:1]).max() < 0.1  # one leg pose (seen as the path turns) while the body travels
    plt.close(ax.figure)

    c, s = np.cos(1.1), np.sin(1.1)
    turned = CanonicalFrame(torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), torch.zeros(3)).apply(walk)
    ax = plot_gait_strip(turned, start=30)
    again = np.array([line.get_xydata() for line in ax.lines[:-1]]).reshape(n, BONES, 2, 2)
    assert np.abs(again - bones).max() < 1e-4
    plt.close(ax.figure)
    with pytest.raises(IndexError, match="out of range"):
        plot_gait_strip(walk, start=len(walk))
    with pytest.raises(ValueError, match="step_s"):
        plot_gait_strip(walk, step_s=0.0)


def test_save_gif_writes_every_strided_frame(tmp_path):
    m = random_motion(T=12)
    path = save_gif(m, tmp_path / "clip.gif", stride=3, given_frames=6)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 4
        assert abs(im.info["duration"] - 100) <= 10  # 30 fps / stride 3 = 10 fps = 100 ms
    with pytest.raises(ValueError, match=r"\.gif"):
        save_gif(m, tmp_path / "clip.mp4")
