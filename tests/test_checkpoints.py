"""Checkpoints are validated, not trusted: every damaged, foreign or implausible file is one
CheckpointError naming the file, from load_checkpoint, load_pretrained, load_pose_prior and
train(resume=...) alike, before anything is allocated or rolled out."""

import datetime
import shutil

import pytest
import torch

import lab.models
from lab.models import (
    CheckpointError,
    PosePrior,
    PosePriorConfig,
    TwoStreamVRNN,
    VRNNConfig,
    load_checkpoint,
    load_pose_prior,
    load_pretrained,
    save_checkpoint,
    save_pose_prior,
)
from lab.models.validate import check_shipped
from lab.train import TrainConfig, train

TINY = dict(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A valid tiny checkpoint and its dict."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ck") / "good.pt"
    save_checkpoint(path, TwoStreamVRNN(VRNNConfig(**TINY)), train_config=TrainConfig(steps=1), step=1)
    return path, torch.load(path, weights_only=True)


def edited(tmp_path, ck, edit):
    """A copy of checkpoint dict ``ck`` changed by ``edit(ck)``, saved as bad.pt."""
    ck = {**ck, "model_config": dict(ck["model_config"]), "state_dict": dict(ck["state_dict"]),
          "train_config": dict(ck["train_config"])}
    edit(ck)
    path = tmp_path / "bad.pt"
    torch.save(ck, path)
    return path


def _set(d, key, value):
    d[key] = value


def _nan_weight(ck):
    name = next(k for k, v in ck["state_dict"].items() if v.is_floating_point() and v.ndim == 2)
    w = ck["state_dict"][name].clone()
    w[0, 0] = float("nan")
    ck["state_dict"][name] = w


CASES = {
    "missing model_class": (lambda ck: ck.pop("model_class"), "missing key 'model_class'"),
    "missing state_dict": (lambda ck: ck.pop("state_dict"), "missing key 'state_dict'"),
    "missing model_config": (lambda ck: ck.pop("model_config"), "missing key 'model_config'"),
    "unknown class": (lambda ck: _set(ck, "model_class", "os.system"), "unknown model class 'os.system'"),
    "width beyond any size": (lambda ck: _set(ck["model_config"], "pose_hidden", 200000),
                              "VRNNConfig.pose_hidden = 200000: must be in 0..65536"),
    "too many parameters": (lambda ck: _set(ck["model_config"], "pose_hidden", 60000), "parameters"),
    "width as a string": (lambda ck: _set(ck["model_config"], "pose_hidden", "32"), "must be an integer"),
    "alpha nan": (lambda ck: _set(ck["model_config"], "alpha", float("nan")), "must be finite"),
    "alpha out of range": (lambda ck: _set(ck["model_config"], "alpha", 2.0), "alpha must be in [0, 1)"),
    "unknown field": (lambda ck: _set(ck["model_config"], "layers", 3), "unknown VRNNConfig fields ['layers']"),
    "config does not fit weights": (lambda ck: _set(ck["model_config"], "pose_hidden", 64), "has shape"),
    "missing weight": (lambda ck: ck["state_dict"].pop("feat_mean"), "missing ['feat_mean']"),
    "NaN weight": (_nan_weight, "contains NaN or inf"),
    "feat_std zero": (lambda ck: _set(ck["state_dict"], "feat_std", torch.zeros(135)), "feat_std"),
    "feat_std inf": (lambda ck: _set(ck["state_dict"], "feat_std", torch.full((135,), float("inf"))), "NaN or inf"),
    "absurd fps": (lambda ck: _set(ck["train_config"], "fps", 1e6), "fps = 1000000.0"),
    "negative step": (lambda ck: _set(ck, "step", -3), "step = -3"),
    "wrong format": (lambda ck: _set(ck, "format", "other/9"), "not a lab checkpoint"),
    "weights edited after saving": (lambda ck: _set(ck["state_dict"], "feat_mean", ck["state_dict"]["feat_mean"] + 1),
                                    "do not match their sha256"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_checkpoints_are_one_clear_error(good, tmp_path, case):
    edit, message = CASES[case]
    path = edited(tmp_path, good[1], edit)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(path)
    assert message in str(e.value) and str(path) in str(e.value)


def test_train_resume_validates_the_same_way(good, tmp_path):
    path = edited(tmp_path, good[1], CASES["feat_std zero"][0])
    with pytest.raises(CheckpointError, match="feat_std"):
        train(TwoStreamVRNN(VRNNConfig(**TINY)), [torch.zeros(40, 135)], TrainConfig(steps=2, lambda_vp=0),
              resume=path, progress=False)


def _unreadable_files(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x80\x04definitely not a checkpoint")
    pickled = tmp_path / "pickled.pt"
    torch.save({"when": datetime.date(2024, 5, 1)}, pickled)  # weights_only refuses arbitrary classes
    truncated = tmp_path / "truncated.pt"
    save_checkpoint(tmp_path / "src.pt", TwoStreamVRNN(VRNNConfig(**TINY)))
    truncated.write_bytes((tmp_path / "src.pt").read_bytes()[:2000])
    return [junk, pickled, truncated]


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")  # torch's note about the junk file
def test_unreadable_files_are_checkpoint_errors_everywhere(tmp_path):
    for path in _unreadable_files(tmp_path):
        for load in (load_checkpoint, load_pose_prior,
                     lambda p: train(TwoStreamVRNN(VRNNConfig(**TINY)), [torch.zeros(40, 135)],
                                     TrainConfig(steps=2, lambda_vp=0), resume=p, progress=False)):
            with pytest.raises(CheckpointError, match="weights_only=True") as e:
                load(path)
            assert str(path) in str(e.value)


def test_random_bytes_in_a_checkpoint_are_detected(good, tmp_path):
    path = tmp_path / "flipped.pt"
    data = bytearray(good[0].read_bytes())
    w = max(good[1]["state_dict"].values(), key=lambda t: t.numel())
    at = bytes(data).find(w.numpy().tobytes()[:64])  # the raw bytes of the largest weight
    assert at > 0
    data[at + 8: at + 72] = torch.randint(0, 256, (64,), generator=torch.Generator().manual_seed(0),
                                          dtype=torch.uint8).numpy().tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="flipped.pt"):
        load_checkpoint(path)


def test_shipped_files_are_checked_against_their_recorded_sha256(tmp_path, monkeypatch):
    src = lab.models.PRETRAINED_DIR
    for name in ("README.md", "vrnn_c_ares_gru.pt", "pose_prior.pt"):
        shutil.copy(src / name, tmp_path / name)
    check_shipped(tmp_path / "vrnn_c_ares_gru.pt")  # intact copies pass
    check_shipped(tmp_path / "pose_prior.pt")
    data = bytearray((tmp_path / "vrnn_c_ares_gru.pt").read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(range(64))
    (tmp_path / "vrnn_c_ares_gru.pt").write_bytes(bytes(data))
    monkeypatch.setattr(lab.models, "PRETRAINED_MODEL", tmp_path / "vrnn_c_ares_gru.pt")
    with pytest.raises(CheckpointError, match="differs from the .* recorded in README.md"):
        load_pretrained()


def test_pose_prior_validated_and_round_trips(tmp_path):
    torch.manual_seed(0)
    prior = PosePrior(PosePriorConfig(hidden=16, latent=4))
    save_pose_prior(prior, tmp_path / "p.pt")
    back = load_pose_prior(tmp_path / "p.pt")
    assert all(torch.equal(a, b) for a, b in zip(prior.state_dict().values(), back.state_dict().values()))
    ck = torch.load(tmp_path / "p.pt", weights_only=True)
    ck["config"]["hidden"] = 200000
    torch.save(ck, tmp_path / "huge.pt")
    with pytest.raises(CheckpointError, match="huge.pt: PosePriorConfig.hidden = 200000"):
        load_pose_prior(tmp_path / "huge.pt")
    ck = torch.load(tmp_path / "p.pt", weights_only=True)
    del ck["config"]
    torch.save(ck, tmp_path / "nocfg.pt")
    with pytest.raises(CheckpointError, match="missing key 'config'"):
        load_pose_prior(tmp_path / "nocfg.pt")
