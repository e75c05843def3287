"""The CMU corpus: the shipped files load, splits are by subject, and the conversion is right on
real clips of the source (``../shared/mocap/cmu_fbx``; skipped where it is absent, required in CI)."""

import csv
import os
import re
import shutil
import tarfile

import numpy as np
import pytest
import torch

from lab.data import corpus as C
from lab.data import load_corpus
from lab.geometry.skeleton import SMPL22
from lab.io.fbx import read_fbx, retarget_fbx
from lab.io.retarget import bone_direction_errors

HAVE_SOURCE = C.SOURCE_DIR.is_dir()
needs_source = pytest.mark.skipif(not HAVE_SOURCE and not os.environ.get("LAB_REQUIRE_MOCAP"),
                                  reason=f"{C.SOURCE_DIR} (the CMU FBX source) is not here")


@pytest.fixture(scope="module")
def manifest():
    return C.corpus_manifest()


@pytest.fixture(scope="module")
def corpus():
    return load_corpus(None)


def test_shipped_corpus_size_and_manifest(manifest, corpus):
    assert manifest["minutes"] >= 60
    assert sum(f.stat().st_size for f in C.CORPUS_DIR.iterdir()) <= 50e6  # the shipped corpus stays under 50 MB
    assert len(corpus) == len(manifest["clips"])
    frames = sum(len(m) for m in corpus)
    assert frames == sum(c["frames"] for c in manifest["clips"])
    assert abs((frames - len(corpus)) / C.CORPUS_FPS / 60 - manifest["minutes"]) < 0.05  # duration: (T - 1) / fps
    for c, m in zip(manifest["clips"], corpus):
        assert m.name == c["clip"] and m.fps == C.CORPUS_FPS == c["fps"]
        assert set(c) >= {"clip", "subject", "description", "category", "frames", "fps", "split"}
    assert all(e["reason"] for e in manifest["excluded"])


def test_splits_are_by_subject_and_test_covers_every_category(manifest):
    subjects = {s: {c["subject"] for c in manifest["clips"] if c["split"] == s} for s in ("train", "val", "test")}
    assert all(subjects.values())
    assert not (subjects["train"] & subjects["val"]) and not (subjects["train"] & subjects["test"])
    assert not (subjects["val"] & subjects["test"])
    cats = {c["category"] for c in manifest["clips"]}
    test_cats = {c["category"] for c in manifest["clips"] if c["split"] == "test"}
    assert test_cats == cats, f"test subjects miss {cats - test_cats}"
    assert {s: sorted(v) for s, v in subjects.items()} == manifest["splits"]


def test_load_corpus_by_split_category_and_rate(manifest):
    test = load_corpus("test")
    assert {m.name for m in test} == {c["clip"] for c in manifest["clips"] if c["split"] == "test"}
    walks = load_corpus("train", categories=["walk"])
    assert walks and all(c["category"] == "walk" for c in manifest["clips"] if c["clip"] in {m.name for m in walks})
    at60 = load_corpus("val", fps=60.0)
    assert all(m.fps == 60.0 for m in at60)
    with pytest.raises(ValueError, match="split"):
        load_corpus("training")


def test_a_split_decodes_to_the_bits_of_the_whole_corpus_and_each_load_is_its_own(corpus, manifest, tmp_path):
    """load_corpus decodes only the chosen clips, from frames undone once per process: the same
    bits as decoding every clip, fresh tensors on every call, and a rewritten file read again."""
    by_name = {m.name: m for m in corpus}
    for split, cats in (("val", None), ("test", ["walk", "acrobatics"]), ("train", ["dance"])):
        got = load_corpus(split, categories=cats)
        want = [c["clip"] for c in manifest["clips"] if c["split"] == split and (cats is None or c["category"] in cats)]
        assert [m.name for m in got] == want and want
        for m in got:
            assert torch.equal(m.rot, by_name[m.name].rot) and torch.equal(m.trans, by_name[m.name].trans)
    assert load_corpus("val", categories=["no such category"]) == []
    first = load_corpus("val")[0]
    first.trans += 1.0  # a caller changing its clip changes no later load
    assert torch.equal(load_corpus("val")[0].trans, by_name[first.name].trans)
    # a rebuilt corpus file (new size and time) is read again, not served from memory
    (tmp_path / "manifest.json").write_text((C.CORPUS_DIR / "manifest.json").read_text())
    shutil.copy(C.CORPUS_DIR / "motion.npz", tmp_path / "motion.npz")
    assert torch.equal(load_corpus("val", path=tmp_path)[0].rot, by_name[first.name].rot)
    with np.load(C.CORPUS_DIR / "motion.npz", allow_pickle=False) as z:
        arrays = {k: z[k].copy() for k in z.files}
    # second differences: +1000, -1000 shift every frame of the first clip by 1000 units in x
    arrays["trans"][0, 0] += 1000
    arrays["trans"][1, 0] -= 1000
    np.savez(tmp_path / "motion.npz", **arrays)
    moved = load_corpus(None, path=tmp_path)[0]
    np.testing.assert_allclose((moved.trans - corpus[0].trans).numpy(),
                               np.tile([1000 * C.TRANS_UNIT, 0, 0], (len(moved), 1)), atol=1e-6)


PLAIN_WALK = re.compile(r"^(slow |normal |quick )?walk( forward| straight)?$")


def test_corpus_bodies_are_upright_and_stand_on_the_floor(corpus, manifest):
    walking, grounded, tall = 0, 0, 0
    for m, info in zip(corpus, manifest["clips"]):
        p = m.joint_positions()
        low = p[..., 2].amin(-1)
        # the floor at z = 0: placed at the source's 24 fps, so resampling to 30 fps and the
        # stored rounding move the percentile by a few millimetres
        assert abs(float(torch.quantile(low, 0.05))) < 0.01, m.name
        # plain walks (the "walk" category also holds crouched, sneaking and basketball-defence
        # walks, and 07_12 "brisk walk" is really a run)
        if PLAIN_WALK.match(C._words(info["description"]).strip()):
            walking += 1
            head = p[:, SMPL22.index("head"), 2] + 0.10  # floor to the head joint plus ~10 cm of skull
            tall += 1.5 < float(head.median()) < 1.9
            grounded += float((low < 0.10).float().mean()) > 0.9  # a foot on the floor
    assert walking >= 50
    assert grounded >= 0.95 * walking, f"only {grounded} of {walking} plain walks keep a foot down"
    assert tall >= 0.95 * walking, f"only {tall} of {walking} plain walks stand 1.5-1.9 m tall"


def test_encoding_round_trip_is_exact_to_the_stored_precision(corpus):
    # decoded clips encode again to within one stored unit (1/8192 per quaternion component,
    # 0.1 mm), and the integer differences decode back exactly
    arrays = C.encode_motions(corpus[:20])
    again = C.decode_motions(arrays, [m.name for m in corpus[:20]], C.CORPUS_FPS)
    for a, b in zip(corpus[:20], again):
        assert float((a.trans - b.trans).abs().max()) <= 1.01e-4
        assert float((a.rot - b.rot).abs().max()) <= 2.5 / C.QUAT_UNIT
    q = np.random.default_rng(0).integers(-2**15, 2**15, size=(50, 22, 4)).astype(np.int16)
    off = np.array([0, 20, 50])
    assert np.array_equal(C._undiff(C._undiff(C._diff(C._diff(q, off), off), off), off), q)


# --- the conversion, checked on the source's real clips -------------------------------------


def _real(clip):
    subject = clip.split("_")[0]
    with tarfile.open(C.SOURCE_DIR / f"subject_{subject}.tar.xz") as tar:
        return tar.extractfile(f"{subject}/{clip}.fbx").read()


@pytest.fixture(scope="module")
def durations():
    with open(C.SOURCE_DIR / "clips.csv", newline="") as f:
        return {r["clip"]: float(r["seconds"]) for r in csv.DictReader(f)}


REAL = {"07_01": "walk", "16_35": "run", "05_02": "dance", "91_01": "walk", "85_01": "acrobatics", "142_01": "walk"}


@needs_source
@pytest.mark.parametrize("clip", list(REAL))
def test_real_clip_retargets_to_the_source_bones(tmp_path, clip, durations):
    path = tmp_path / f"{clip}.fbx"
    path.write_bytes(_real(clip))
    skel = read_fbx(path)
    m, src = retarget_fbx(skel)
    # fps and duration as the source (the exporter's added T-pose frame dropped)
    assert m.fps == 24.0 and abs(m.duration - durations[clip]) <= 1.5 / 24
    # every fitted SMPL22 bone points along the source file's own bone (joint positions of the file)
    ang, names = bone_direction_errors(m.rot.double(), m.trans.double(), torch.from_numpy(skel.positions()), src)
    assert float(np.percentile(ang.numpy(), 95)) < 1.0 and len(names) >= 13
    # upright: head above the pelvis in the middle of the clip; the source is a human's size
    p = m.joint_positions()
    rest = skel.world(skel.rest)[:, :3, 3] * skel.unit
    assert 1.3 < float(rest[:, 1].max() - rest[:, 1].min()) < 2.0  # joint extent, toes to head, m
    if REAL[clip] == "walk":
        assert float((p[:, SMPL22.index("head"), 2] > p[:, 0, 2] + 0.4).float().mean()) > 0.99
        assert float((p[..., 2].amin(-1) < 0.10).float().mean()) > 0.9
        # left is left: walking forward, the body faces where it goes (a mirrored or swapped
        # body would walk backwards); SMPL faces +Z in its rest frame
        v = m.trans[10:, :2] - m.trans[:-10, :2]
        facing = (m.rot[:-10, 0] @ torch.tensor([0.0, 0, 1]))[:, :2]
        moving = v.norm(dim=-1) > 0.05
        cos = (v[moving] * facing[moving]).sum(-1) / (v[moving].norm(dim=-1) * facing[moving].norm(dim=-1))
        assert float(cos.median()) > 0.8
        speed = float(v.norm(dim=-1).median()) * m.fps / 10
        assert 0.5 < speed < 2.0


@needs_source
def test_make_corpus_rebuilds_the_shipped_clips(tmp_path, manifest, corpus):
    # one subject, rebuilt from the source, against the shipped corpus: the stored integers
    # agree exactly (bit for bit) where the float arithmetic matches this machine's; the
    # tolerance is one stored unit (1/8192 per quaternion component, 0.1 mm)
    subject = 7
    man = C.build_corpus(C.SOURCE_DIR, tmp_path, subjects=[subject], workers=1)
    rebuilt = load_corpus(None, path=tmp_path)
    shipped = {m.name: m for m in corpus}
    assert [c["clip"] for c in man["clips"]] == [c["clip"] for c in manifest["clips"] if c["subject"] == subject]
    for m in rebuilt:
        ref = shipped[m.name]
        assert len(m) == len(ref)
        assert float((m.trans - ref.trans).abs().max()) <= 1.5e-4
        assert float((m.rot - ref.rot).abs().max()) <= 5e-4


def test_categories_and_exclusions_from_descriptions():
    assert C.categorize("walk") == "walk"
    assert C.categorize("run/jog") == "run"
    assert C.categorize("salsa dance") == "dance"
    assert C.categorize("basketball - dribble") == "sport"
    assert C.categorize("cartwheel") == "acrobatics"
    assert C.categorize("sit down") == "everyday"
    assert C.exclusion_reason("climb ladder") is not None
    assert C.exclusion_reason("walk on uneven terrain") is not None
    assert C.exclusion_reason("swimming") is not None
    assert C.exclusion_reason("walk") is None


def test_check_clip_rejects_broken_motion(corpus):
    good = corpus[0]
    assert C.check_clip(good).problem is None
    jumpy = good[: len(good)]
    jumpy.trans = jumpy.trans.clone()
    jumpy.trans[len(jumpy) // 2:, 0] += 5.0  # a teleport
    assert "pelvis jumps" in C.check_clip(jumpy).problem
    sunk = good[: len(good)]
    sunk.trans = sunk.trans - torch.tensor([0, 0, 0.5])
    assert "sunk" in C.check_clip(sunk).problem
    flipped = good[: len(good)]
    flipped.rot = flipped.rot.clone()
    flipped.rot[:, 0] = torch.diag(torch.tensor([1.0, -1, -1])) @ flipped.rot[:, 0]  # upside down
    low = flipped.joint_positions()[..., 2].amin(-1)  # standing on its head, on the floor
    flipped.trans = flipped.trans - torch.stack([torch.zeros_like(low), torch.zeros_like(low), low], -1)
    assert "head above the pelvis" in C.check_clip(flipped).problem
    stepped = good[: len(good)]
    stepped.trans = stepped.trans + torch.tensor([0, 0, 0.3])  # on a 30 cm platform
    assert "off the floor" in C.check_clip(stepped).problem
    assert "shorter" in C.check_clip(good[:10]).problem


def test_bad_corpus_file_is_named(tmp_path):
    (tmp_path / "manifest.json").write_text((C.CORPUS_DIR / "manifest.json").read_text())
    (tmp_path / "motion.npz").write_bytes(b"not a zip")
    with pytest.raises(Exception, match="motion.npz"):
        load_corpus(None, path=tmp_path)




def test_no_motion_is_shared_between_splits(manifest, corpus):
    """The FBX library holds some CMU trials under two subject numbers (subject 77's under 139's,
    a test subject): no clip of one split copies a clip of another, and the check finds a copy
    planted across splits, keeping the test split's."""
    splits = [c["split"] for c in manifest["clips"]]
    assert C.cross_split_copies(corpus, splits) == {}
    assert any("a copy of 139_" in e["reason"] for e in manifest["excluded"] if e["clip"].startswith("77_"))
    test_i = splits.index("test")
    planted = corpus + [corpus[test_i]]
    assert C.cross_split_copies(planted, splits + ["val"]) == {len(corpus): test_i}
    assert C.cross_split_copies(planted, splits + ["test"]) == {}  # a copy within one split is no leak
