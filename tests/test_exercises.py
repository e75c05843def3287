"""lab.exercises: every checker accepts the right answer, refuses wrong ones with a reason, and
reveals nothing for the placeholder; every exercise of the notebooks is registered."""

import json
import math
import re

import pytest
import torch
from conftest import ROOT

import lab.exercises as X
from lab.geometry import rotations as rot

# right answers, as a student would write them (the notebooks' solution cells check the same)
RIGHT = {
    "00.1": 18000,
    "01.1": lambda phi: [math.cos(phi), math.sin(phi), 0, -math.sin(phi), math.cos(phi), 0],
    "01.2": lambda r: torch.stack([r[..., 0], r[..., 3], torch.linalg.cross(r[..., :3], r[..., 3:])[..., 0],
                                   r[..., 1], r[..., 4], torch.linalg.cross(r[..., :3], r[..., 3:])[..., 1]], -1),
    "01.3": [0, 0, 0, 0],
    "02.1": torch.eye(3),
    "02.3": lambda phi, r: 2 * abs(math.sin(phi / 2)) * float(r[:2].norm()),
    "03.1": "b",
    "03.2": 0,
    "03.3": lambda H, P0, R: H @ torch.linalg.inv(torch.linalg.inv(P0) + H.T @ torch.linalg.inv(R) @ H) @ H.T + R,
    "03.4": lambda H, P0, R: 0.5 * torch.trace(torch.linalg.inv(R) @ H @ P0 @ H.T),
    "04.1": 1,
    "04.2": (lambda s: s / torch.sqrt(1 + s**2), lambda s: (1 + s**2) ** -1.5),
    "04.3": lambda mu, v: mu**4 + 6 * mu**2 * v + 3 * v**2,
    "04.4": lambda x, s2, lam: (x / (1 + lam * s2), lam * s2 / (1 + lam * s2)),
    "05.1": 22,
    "05.2": 0.9 / math.sqrt(0.19),
    "05.3": 0.0,
    "07.1": (0.0, 0.0),
    "07.3": ("forward", "reverse"),
    "08.1": "b",
    "08.2": "B",
    "08.3": 50 / math.sqrt(2501),
    "09.1": "a",
    "09.2": "b",
    "09.3": "(b)",
}

WRONG = {
    "00.1": (72000, "120 Hz"),
    "01.1": (lambda phi: [math.cos(phi), -math.sin(phi), 0, math.sin(phi), math.cos(phi), 0], "rows"),
    "01.2": (lambda r: rot.matrix_to_rot6d(rot.rot6d_to_matrix(r).transpose(-1, -2)), "rot6d_to_matrix"),
    "01.3": ([1, 0, 0, 0], "one of the two targets"),
    "02.1": (rot.rotation_about_z(1.0), "change nothing"),
    "02.3": (lambda phi, r: 2 * abs(math.sin(phi / 2)) * float(r.norm()), "horizontal"),
    "03.1": ("a", "inside the ELBO"),
    "03.2": (-1, "never negative"),
    "03.3": (lambda H, P0, R: H @ P0 @ H.T + R, "true predictive"),
    "03.4": (lambda H, P0, R: torch.trace(torch.linalg.inv(R) @ H @ P0 @ H.T), "factor 2"),
    "04.1": (0.5, "too small"),
    "04.2": ((lambda s: -s / torch.sqrt(1 + s**2), lambda s: s), "paper prints a minus"),
    "04.3": (lambda mu, v: mu**4 + v, "too small"),
    "04.4": (lambda x, s2, lam: (x, 1.0), "mu_star"),
    "05.1": (10, "time constant"),
    "05.2": (0.9, "not s"),
    "05.3": (0.0123, "posterior_sees_next=True"),
    "06.1": (0.0, "0 apart"),  # (the 06 checkers that roll out are checked by nbval: 06's solution cells)
    "06.2": ("airborne_s", "list of measure names"),
    "06.3": (-1.0, "positive number"),
    "07.1": ((0.3, 0.1), "reversing time"),
    "07.2": (0.5, "noise"),
    "07.3": (("reverse", "reverse"), "for noise"),
    "08.1": ("d", "multiplied by 1 - α"),
    "08.3": (1.2, "above 1"),
    "09.3": ("c", "fewer ratings"),
    "02b.1": ("walk", "another has fewer"),
}


@pytest.mark.parametrize("ex_id", sorted(X.EXERCISES))
def test_placeholder_asks_for_an_answer(ex_id):
    r = X.check(ex_id, ...)
    assert r.ok is None and "Set `answer`" in r.message and not r


@pytest.mark.parametrize("ex_id", sorted(RIGHT))
def test_right_answer_is_accepted(ex_id):
    r = X.check(ex_id, RIGHT[ex_id])
    assert r.ok is True, r.message


@pytest.mark.parametrize("ex_id", sorted(WRONG))
def test_wrong_answer_is_refused_with_a_reason(ex_id):
    answer, reason = WRONG[ex_id]
    r = X.check(ex_id, answer)
    assert r.ok is False and reason in r.message, r.message


def test_data_grounded_answers():
    from lab.data import load_sample
    from lab.data.corpus import corpus_manifest, minutes_by
    from lab.eval import metrics as M
    from lab.motion.canonical import canonicalize
    from lab.runs import experiments as E

    walk = load_sample("walk")
    diff = (canonicalize(walk[10:])[0].trans - canonicalize(walk)[0][10:].trans).abs().max().item()
    assert X.check("02.2", diff) and not X.check("02.2", 0.0) and not X.check("02.2", 10 * diff)
    real = dict(E.test_features(30.0))["dance_b"]
    assert X.check("07.2", M.pser(real[:1].expand(len(real), -1), real)) and X.check("07.2", -1)
    minutes = minutes_by(corpus_manifest(), "category", split="train")
    assert X.check("02b.1", min(minutes, key=minutes.get).upper())
    assert "not a category" in X.check("02b.1", "swimming").message


def test_a_student_function_that_raises_is_reported_not_raised():
    r = X.check("01.1", lambda phi: 1 / 0)
    assert r.ok is False and "ZeroDivisionError" in r.message
    r = X.check("04.2", 3)
    assert r.ok is False and "pair" in r.message


def test_unknown_exercise_names_the_known_ones():
    with pytest.raises(KeyError, match="no exercise '99.1'.*01.1"):
        X.check("99.1", 1)


def test_result_shows_as_markdown_without_the_solution():
    r = X.check("08.3", 0.5)
    assert r._repr_markdown_().startswith("**Exercise 08.3: ❌ not yet.**")
    assert "0.9998" not in r.message and "0.9998" not in str(r)


def _notebook_exercise_ids():
    ids = {}
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        for c in json.loads(p.read_text())["cells"]:
            if "exercise" in c["metadata"].get("tags", []):
                ids[c["metadata"]["exercise"]] = p.name
    return ids


def test_every_notebook_exercise_is_registered_and_every_registered_one_is_used():
    ids = _notebook_exercise_ids()
    assert set(ids) <= set(X.EXERCISES), set(ids) - set(X.EXERCISES)
    assert set(X.EXERCISES) <= set(ids), f"registered but in no notebook: {set(X.EXERCISES) - set(ids)}"
    for ex_id, name in ids.items():  # "07.2" lives in 07_*.ipynb, "02b.1" in 02b_*.ipynb
        assert re.fullmatch(r"\d\d[a-z]?\.\d+", ex_id) and name.startswith(ex_id.split(".")[0]), (ex_id, name)
