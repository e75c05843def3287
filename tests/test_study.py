"""lab.eval.study: blinding, seeded shuffle, prefix splits, the ratings CSV, analysis and tests."""

import json
import math
import multiprocessing

import numpy as np
import pytest
import torch

import lab.data
from lab.apps.study_app import RatingWidget
from lab.eval import study as S
from lab.eval.study import GROUND_TRUTH, Rating, StudyFormatError


@pytest.fixture(scope="module")
def test_clips():
    return lab.data.load_split("test", fps=30.0)


@pytest.fixture(scope="module")
def study(test_clips):
    return S.build_study(test_clips, {"zero-velocity": S.zero_velocity}, seed=3)


def _now():
    return "2024-05-01T14:03:00+00:00"


def _csv(path, study, rows, header=None, columns="rater_id,clip_id,score,timestamp"):
    header = header or f"# perpetual-motion-lab ratings v1; study={study.study_id}"
    path.write_text("\n".join([header, columns, *rows]) + "\n")
    return path


# ----------------------------------------------------------------------------- building
@pytest.mark.parametrize("n, expected", [(240, (1, 24, 120)), (25, (1, 2, 12)), (77, (1, 7, 38)), (5, (1, 1, 2))])
def test_prefix_frames(n, expected):
    assert tuple(S.prefix_frames(n, p) for p in S.PREFIXES) == expected
    with pytest.raises(ValueError, match="unknown prefix"):
        S.prefix_frames(n, "25%")


def test_study_contents_and_splits(study, test_clips):
    key = study.key
    # 3 seed clips x (1 control + 3 prefixes x 1 model) clips
    assert len(study.clips) == 12 and set(key) == set(study.ids)
    lengths = {m.name: len(m) for m in test_clips}
    for c in study.clips:
        e = key[c.id]
        assert c.n_frames == min(240, lengths[e.seed_clip]) == len(study.motion(c.id))
        assert c.given_frames == e.given_frames == S.prefix_frames(c.n_frames, e.prefix)
    # every model clip starts with exactly its given prefix of the real clip, then differs
    by_name = {m.name: m for m in test_clips}
    for c in study.clips:
        e, m = key[c.id], study.motion(c.id)
        real = by_name[e.seed_clip][: c.n_frames]
        g = c.given_frames
        assert torch.allclose(m.rot[:g], real.rot[:g]) and torch.allclose(m.trans[:g], real.trans[:g])
        if e.source == GROUND_TRUTH:
            assert torch.allclose(m.rot, real.rot)
        else:  # zero velocity holds the last given pose
            assert torch.allclose(m.rot[g:], real.rot[g - 1].expand_as(m.rot[g:]))
    assert sum(e.source == GROUND_TRUTH for e in key.values()) == 3


def test_blinding(study, tmp_path):
    """Ids, file names, motion names and the public study.json reveal neither model nor clip."""
    ids = study.ids
    assert len(set(ids)) == len(ids)
    assert all(len(i) == 8 and i[0] == "c" and int(i[1:], 16) >= 0 for i in ids)
    assert all(study.motion(i).name == i for i in ids)
    study.save(tmp_path)
    public = (tmp_path / "study.json").read_text()
    for word in ["zero", "velocity", "ground", "truth", "run", "dance", "spinkick", "1-frame", "10%", "50%"]:
        assert word not in public, word
    assert "zero-velocity" in (tmp_path / "key.json").read_text()
    assert sorted(p.stem for p in (tmp_path / "clips").glob("*.npz")) == sorted(ids)
    # the showing order does not follow the plan order (ground truth first, then models)
    sources = [study.key[i].source for i in ids]
    assert sources != sorted(sources, key=lambda s: s != GROUND_TRUTH)


def test_key_round_trip(study, tmp_path):
    study.save(tmp_path)
    back = S.Study.load(tmp_path)
    assert back.key == study.key and back.clips == study.clips and back.models == study.models
    assert back.study_id == study.study_id and back.seed == study.seed
    for i in study.ids[:3]:
        assert torch.allclose(back.motion(i).rot, study.motion(i).rot.float(), atol=1e-5)
        assert torch.allclose(back.motion(i).trans, study.motion(i).trans.float(), atol=1e-5)
    blind = S.Study.load(tmp_path, with_key=False)
    assert blind.key is None and blind.ids == study.ids
    with pytest.raises(StudyFormatError, match="key.json"):
        S.analyse([], blind)


def test_study_load_refuses_bad_folder(study, tmp_path):
    with pytest.raises(StudyFormatError, match="study.json: file not found"):
        S.Study.load(tmp_path)
    study.save(tmp_path)
    (tmp_path / "study.json").write_text('{"format": "something else"}')
    with pytest.raises(StudyFormatError, match="study.json: not a 'perpetual-motion-lab study' file"):
        S.Study.load(tmp_path)


def test_seeded_shuffle_is_reproducible(test_clips, study):
    again = S.build_study(test_clips, {"zero-velocity": S.zero_velocity}, seed=3)
    assert again.ids == study.ids and again.key == study.key and again.study_id == study.study_id
    other = S.build_study(test_clips, {"zero-velocity": S.zero_velocity}, seed=4)
    assert set(other.ids).isdisjoint(study.ids)
    order = [(other.key[i].source, other.key[i].seed_clip, other.key[i].prefix) for i in other.ids]
    assert order != [(study.key[i].source, study.key[i].seed_clip, study.key[i].prefix) for i in study.ids]
    # raters get their own, reproducible order of the same clips
    assert study.order_for("ana") == study.order_for("ana") != study.order_for("ben")
    assert sorted(study.order_for("ana")) == sorted(study.ids)


def test_study_id_depends_on_the_design(test_clips, study, tmp_path):
    """Same seed, other models (or clips): another study id, so its CSVs are refused."""
    other = S.build_study(test_clips, {"statue": S.zero_velocity}, seed=3)
    assert other.study_id != study.study_id
    fewer = S.build_study(test_clips[:2], {"zero-velocity": S.zero_velocity}, seed=3)
    assert fewer.study_id not in (study.study_id, other.study_id)
    p = S.append_ratings(tmp_path / "other.csv", other, [Rating("ana", other.ids[0], 3, _now())])
    with pytest.raises(StudyFormatError, match="other.csv, line 1: ratings of study"):
        S.read_ratings(p, study)
    assert S.build_study(test_clips, {}, seed=3, study_id="class-2024").study_id == "class-2024"
    with pytest.raises(ValueError, match="study id 'class 2024'"):
        S.build_study(test_clips, {}, study_id="class 2024")


def test_control_prefixes_are_random(test_clips):
    st = S.build_study(test_clips, {}, controls=10, seed=0)
    prefixes = [e.prefix for e in st.key.values()]
    assert len(prefixes) == 30 and set(prefixes) == set(S.PREFIXES)


def test_build_refuses_bad_input(test_clips):
    with pytest.raises(ValueError, match="distinct non-empty names"):
        S.build_study([test_clips[0], test_clips[0]], {})
    with pytest.raises(ValueError, match="reserved"):
        S.build_study(test_clips, {GROUND_TRUTH: S.zero_velocity})
    short = lambda prefix, n, seed: prefix  # noqa: E731  a generator that forgets to generate
    with pytest.raises(ValueError, match="model 'lazy' returned"):
        S.build_study(test_clips, {"lazy": short})


# ----------------------------------------------------------------------------- ratings CSV
def test_append_never_overwrites(study, tmp_path):
    p = tmp_path / "ana.csv"
    a, b, c = study.ids[:3]
    S.append_ratings(p, study, [Rating("ana", a, 4, _now())])
    S.append_ratings(p, study, [Rating("ana", b, 2, _now()), Rating("ana", c, 0, _now())])
    lines = p.read_text().splitlines()
    assert lines[0] == f"# perpetual-motion-lab ratings v1; study={study.study_id}"
    assert lines[1] == "rater_id,clip_id,score,timestamp" and len(lines) == 5
    assert [(r.clip_id, r.score) for r in S.read_ratings(p, study)] == [(a, 4), (b, 2), (c, 0)]
    # a bad new rating writes nothing at all
    before = p.read_bytes()
    with pytest.raises(ValueError, match="score 7"):
        S.append_ratings(p, study, [Rating("ana", a, 3, _now()), Rating("ana", b, 7, _now())])
    assert p.read_bytes() == before
    # a file without a final newline is continued on a new line, not glued to the last row
    p.write_bytes(before.rstrip(b"\n"))
    S.append_ratings(p, study, [Rating("ana", study.ids[3], 5, _now())])
    assert len(S.read_ratings(p, study)) == 4


def test_append_refuses_foreign_file(study, tmp_path):
    p = tmp_path / "notes.csv"
    p.write_text("my,own,data\n1,2,3\n")
    with pytest.raises(StudyFormatError, match="notes.csv, line 1: not a ratings file"):
        S.append_ratings(p, study, [Rating("ana", study.ids[0], 4, _now())])
    assert p.read_text() == "my,own,data\n1,2,3\n"


@pytest.mark.parametrize("header, columns, row, match", [
    ("# perpetual-motion-lab ratings v1; study=study-0000000", None, None, "line 1: ratings of study 'study-0000000'"),
    ("# perpetual-motion-lab ratings v2; study={sid}", None, None, "line 1: ratings format v2"),
    ("rater_id,clip_id,score,timestamp", None, None, "line 1: not a ratings file"),
    (None, "rater,clip,score", None, "line 2: columns are"),
    (None, None, "ana,{cid},6,{ts}", "line 4: score 6 is not an integer 0..5"),
    (None, None, "ana,{cid},3.5,{ts}", "line 4: score '3.5'"),
    (None, None, "ana,c0000000,3,{ts}", "line 4: clip id 'c0000000' is not in study"),
    (None, None, "ana,{cid},3,yesterday", "line 4: timestamp 'yesterday' is not ISO 8601"),
    (None, None, "ana,{cid},3", "line 4: 3 fields"),
    (None, None, "ana lee,{cid},3,{ts}", "line 4: rater id 'ana lee'"),
])
def test_malformed_csv_is_refused(study, tmp_path, header, columns, row, match):
    cid, ts = study.ids[0], _now()
    rows = [f"ana,{study.ids[1]},4,{ts}"] + ([row.format(cid=cid, ts=ts)] if row else [])
    p = _csv(tmp_path / "bad.csv", study, rows, header and header.format(sid=study.study_id),
             columns or "rater_id,clip_id,score,timestamp")
    with pytest.raises(StudyFormatError, match=match) as err:
        S.read_ratings(p, study)
    assert str(err.value).startswith(str(p))


def test_csv_of_another_study_is_refused(study, test_clips, tmp_path):
    other = S.build_study(test_clips, {}, seed=99)
    p = tmp_path / "other.csv"
    S.append_ratings(p, other, [Rating("ana", other.ids[0], 3, _now())])
    with pytest.raises(StudyFormatError, match=f"other.csv, line 1: ratings of study '{other.study_id}'"):
        S.read_ratings(p, study)
    # a forged header does not help: the clip ids are unknown
    p.write_text(p.read_text().replace(other.study_id, study.study_id))
    with pytest.raises(StudyFormatError, match="line 3: clip id .* is not in study"):
        S.read_ratings(p, study)


def test_merge_detects_duplicates_and_conflicts(study, tmp_path):
    a, b, c = study.ids[:3]
    ana = S.append_ratings(tmp_path / "ana.csv", study, [Rating("ana", a, 4, _now()), Rating("ana", b, 2, _now())])
    ben = S.append_ratings(tmp_path / "ben.csv", study, [Rating("ben", a, 5, _now()), Rating("ben", c, 1, _now())])
    copy = tmp_path / "ana_copy.csv"
    copy.write_text(ana.read_text())
    merged = S.merge_ratings([ana, ben, copy], study)
    assert len(merged.ratings) == 4
    assert merged.duplicates == [f"ana/{a}: ana.csv, line 3 = ana_copy.csv, line 3",
                                 f"ana/{b}: ana.csv, line 4 = ana_copy.csv, line 4"]
    S.append_ratings(copy, study, [Rating("ana", c, 3, _now())])  # the copy goes on, still consistent
    assert len(S.merge_ratings([ana, copy], study).ratings) == 3
    # ana re-scores clip a on another laptop: each file is consistent, together they conflict
    laptop = S.append_ratings(tmp_path / "ana_laptop.csv", study, [Rating("ana", a, 1, _now())])
    with pytest.raises(StudyFormatError,
                       match=rf"ana_laptop.csv: rater 'ana' scored clip '{a}' 1 here but 4 in ana.csv, line 3"):
        S.merge_ratings([ana, copy, laptop], study)


def test_append_refuses_to_change_a_score(study, tmp_path):
    a, b = study.ids[:2]
    p = S.append_ratings(tmp_path / "ana.csv", study, [Rating("ana", a, 4, _now())])
    before = p.read_bytes()
    with pytest.raises(ValueError, match=rf"rater 'ana' already scored clip '{a}' 4 \(ana.csv, line 3\); "
                                         r"ratings are never changed"):
        S.append_ratings(p, study, [Rating("ana", b, 3, _now()), Rating("ana", a, 2, _now())])
    assert p.read_bytes() == before  # nothing of the refused batch was written
    with pytest.raises(ValueError, match="the same batch"):
        S.append_ratings(p, study, [Rating("ana", b, 3, _now()), Rating("ana", b, 5, _now())])
    # the same score again is not written twice; another rater may score the clip differently
    S.append_ratings(p, study, [Rating("ana", a, 4, _now()), Rating("ben", a, 1, _now())])
    assert len(S.read_ratings(p, study)) == 2 and len(p.read_text().splitlines()) == 2 + 2
    S.append_ratings(p, study, [Rating("ana", a, 4, _now())])  # idempotent
    assert len(p.read_text().splitlines()) == 4


# ----------------------------------------------------------------------------- analysis
def test_analysis_numbers(study):
    key = study.key
    gt = [i for i in study.ids if key[i].source == GROUND_TRUTH]
    zv = {p: [i for i in study.ids if key[i].source == "zero-velocity" and key[i].prefix == p] for p in S.PREFIXES}
    ratings = [Rating("r1", gt[0], 5, _now()), Rating("r2", gt[0], 4, _now()), Rating("r1", gt[1], 3, _now()),
               Rating("r1", zv["1-frame"][0], 1, _now()), Rating("r2", zv["1-frame"][0], 2, _now()),
               Rating("r1", zv["1-frame"][1], 0, _now()),  # could not play: excluded
               Rating("r1", zv["50%"][0], 4, _now())]
    res = S.analyse(ratings, study)
    assert res.rows == [GROUND_TRUTH, "zero-velocity"] and res.columns == [*S.PREFIXES, "all"]
    assert (res.n_valid, res.n_invalid) == (6, 1) and math.isclose(res.valid_fraction, 6 / 7)
    c = res.cells[(GROUND_TRUTH, "all")]
    assert (c.n, c.mean) == (3, 4.0) and math.isclose(c.std, 1.0)
    c = res.cells[("zero-velocity", "1-frame")]
    assert (c.n, c.mean) == (2, 1.5) and math.isclose(c.std, np.std([1, 2], ddof=1))
    c = res.cells[("zero-velocity", "50%")]
    assert (c.n, c.mean) == (1, 4.0) and math.isnan(c.std) and str(c) == "4.00 (n=1)"
    assert ("zero-velocity", "10%") not in res.cells
    md = res.to_markdown()
    assert "| zero-velocity | 1.50±0.71 (n=2) | — | 4.00 (n=1) | 2.33±1.53 (n=3) |" in md
    assert "1 'could not play' excluded" in md and "<table>" in res._repr_html_()


def test_significance_sanity():
    same = [1, 2, 2, 3, 3, 3, 4, 4, 5] * 3
    t = S.mann_whitney(same, list(same))
    assert t.p > 0.9 and math.isclose(t.p_superiority, 0.5)
    rng = np.random.default_rng(0)
    t = S.mann_whitney(list(rng.integers(1, 3, 30)), list(rng.integers(4, 6, 30)))
    assert t.p < 1e-6 and t.p_superiority == 0.0
    with pytest.raises(ValueError, match="needs scores on both sides"):
        S.mann_whitney([], [3])


def test_pairwise_tests_with_holm(study):
    res = S.StudyResults(["a", "b", "c"], ["all"], {}, {("a", "all"): [1, 2, 1, 2, 1, 1, 2, 1] * 2,
                                                         ("b", "all"): [5, 4, 5, 4, 5, 5, 4, 5] * 2,
                                                         ("c", "all"): [1, 2, 1, 2, 1, 2, 1, 1] * 2}, 48, 0, [])
    tests = {(t.a, t.b): t for t in S.pairwise_tests(res)}
    assert set(tests) == {("a", "b"), ("a", "c"), ("b", "c")}
    assert tests[("a", "b")].p < 1e-4 and tests[("a", "c")].p > 0.5
    for t in tests.values():
        assert t.p <= t.p_holm <= 1.0
    smallest = min(tests.values(), key=lambda t: t.p)
    assert math.isclose(smallest.p_holm, min(1.0, 3 * smallest.p))


# ----------------------------------------------------------------------------- simulated rater
def test_plausibility_prefers_real_motion(study):
    train = lab.data.load_split("train", fps=30.0)
    bands = S.reference_bands(train, window=30)
    for s, (lo, hi) in bands.items():
        assert 0 <= lo < hi, s
    # a statue (1 given frame, then frozen) is far less plausible than the real clips
    frozen = [i for i in study.ids if study.key[i].source != GROUND_TRUTH and study.key[i].prefix == "1-frame"]
    assert all(S.plausibility(study.motion(i), bands) < 0.01 for i in frozen)
    assert np.mean([S.plausibility(m, bands) for m in train]) > 0.5
    r1, r2 = S.SimulatedRater("x", bands, seed=1), S.SimulatedRater("x", bands, seed=1)
    assert r1.rater_id == "sim-x"
    assert [r.score for r in r1.rate(study)] == [r.score for r in r2.rate(study)]
    res = S.analyse(S.SimulatedRater("y", bands, seed=2, p_invalid=0).rate(study), study)
    assert "SIMULATED" in res.caption()


def test_rating_widget_appends_and_resumes(study, tmp_path):
    pytest.importorskip("pythreejs")
    p = tmp_path / "ana.csv"
    w = RatingWidget(study, p, "ana")
    first = w.current
    assert first == study.order_for("ana")[0] and w.next_button.disabled
    w.buttons.value = 4
    assert not w.next_button.disabled
    w.next_button.click()
    assert w.current == study.order_for("ana")[1] and w.buttons.value is None
    w.submit(0)
    assert [(r.clip_id, r.score) for r in S.read_ratings(p, study)] == [(first, 4), (study.order_for("ana")[1], 0)]
    again = RatingWidget(study, p, "ana")  # a new session skips what ana already rated
    assert again.current == study.order_for("ana")[2] and len(again.queue) == len(study.ids) - 2
    with pytest.raises(ValueError, match="choose a score"):
        again.submit()


# ----------------------------------------------------------------------------- many writers
def _append_one_by_one(path, study, rater, barrier, scores):
    """A child process: wait for the others, then append one rating per call, like a widget."""
    barrier.wait()
    for cid, score in zip(study.ids, scores):
        S.append_ratings(path, study, [Rating(rater, cid, score, _now())])


def test_concurrent_appends_keep_every_rating_exactly_once(study, tmp_path):
    path = tmp_path / "shared.csv"
    ctx = multiprocessing.get_context("fork")  # the children only write CSVs (no torch work)
    barrier = ctx.Barrier(4)
    procs = [ctx.Process(target=_append_one_by_one, args=(path, study, f"p{k}", barrier, [1 + k] * len(study.ids)))
             for k in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    got = S.read_ratings(path, study)
    assert len(got) == 4 * len(study.ids) == len(path.read_text().splitlines()) - 2
    assert {(r.rater_id, r.clip_id, r.score) for r in got} == {
        (f"p{k}", cid, 1 + k) for k in range(4) for cid in study.ids}
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".shared.csv.") and f.suffix != ".lock"]


def _rate_first_clip(path, study, score, barrier):
    barrier.wait()
    try:
        S.append_ratings(path, study, [Rating("eve", study.ids[0], score, _now())])
    except ValueError:
        raise SystemExit(3) from None  # refused: the other process scored it first


def test_concurrent_conflicting_scores_one_wins(study, tmp_path):
    path = tmp_path / "eve.csv"
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_rate_first_clip, args=(path, study, score, barrier)) for score in (2, 5)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=60)
    assert sorted(p.exitcode for p in procs) == [0, 3]
    (r,) = S.read_ratings(path, study)
    assert r.score == (2 if procs[0].exitcode == 0 else 5)


def test_doubled_rows_count_once_and_conflicts_in_a_file_are_refused(study, tmp_path):
    a, b = study.ids[:2]
    rows = [f"ana,{a},4,{_now()}", f"ana,{b},2,{_now()}"]
    doubled = _csv(tmp_path / "doubled.csv", study, rows + rows)
    got = S.read_ratings(doubled, study)
    assert [(r.clip_id, r.score) for r in got] == [(a, 4), (b, 2)]
    assert S.analyse(got + got, study).n_valid == 2  # passed in twice: still 2 ratings
    conflict = _csv(tmp_path / "conflict.csv", study, rows + [f"ana,{a},1,{_now()}"])
    with pytest.raises(StudyFormatError, match=rf"conflict.csv, line 5: rater 'ana' scored clip '{a}' 1 here "
                                               r"but 4 in conflict.csv, line 3"):
        S.read_ratings(conflict, study)
    with pytest.raises(ValueError, match="both 4 and 1"):
        S.analyse([Rating("ana", a, 4, _now()), Rating("ana", a, 1, _now())], study)


@pytest.mark.parametrize("rater", ["eve\n", "eve ", "zoë", "a,b", "", "x" * 65, "../eve"])
def test_rater_ids_are_strict(study, tmp_path, rater):
    with pytest.raises(ValueError, match="is not 1-64 ASCII letters"):
        S.append_ratings(tmp_path / "r.csv", study, [Rating(rater, study.ids[0], 3, _now())])
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("bad_id", ["../../../outside", "clips/x", "..", "a.b", "c\\d", ""])
def test_clip_ids_cannot_leave_the_study_folder(study, tmp_path, bad_id):
    folder = study.save(tmp_path / "s")
    public = json.loads((folder / "study.json").read_text())
    public["clips"][0]["id"] = bad_id
    (folder / "study.json").write_text(json.dumps(public))
    with pytest.raises(StudyFormatError, match="study.json: clip id .* is not 1-64 ASCII letters"):
        S.Study.load(folder, with_key=False)
