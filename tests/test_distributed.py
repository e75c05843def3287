"""Data-parallel training (``lab.distributed``): a 2-process gloo run started by torchrun gives the
loss of a single process over the same global batch; the pieces it is made of."""

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from lab import distributed
from lab.cli import main
from lab.data import load_sample
from lab.data.prepare import PreparedClips, prepare_dataset
from lab.io import save_amass
from lab.train import prepare_clips, sample_batch

TRAIN = ["--config", "tiny", "--steps", "4", "--batch-size", "8", "--seq-len", "16", "--lambda-vp", "0",
         "--threads", "1", "--no-progress"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    torch.set_num_threads(1)
    base = tmp_path_factory.mktemp("ddp")
    for i, n in enumerate(["walk", "jump", "kick", "punch", "dance_a", "crawl"]):
        d = base / "src" / "Lab" / f"s{i % 3}"
        d.mkdir(parents=True, exist_ok=True)
        save_amass(load_sample(n), d / f"{n}_poses.npz")
    prepare_dataset(base / "src", base / "out", workers=1, val_fraction=0, test_fraction=0, progress=False)
    return base / "out"


def test_rows_split_the_global_batch():
    ranks = [distributed.DistContext(r, 4, r) for r in range(4)]
    assert [c.rows(8) for c in ranks] == [slice(0, 2), slice(2, 4), slice(4, 6), slice(6, 8)]
    assert ranks[0].main and not ranks[1].main
    with pytest.raises(ValueError, match="multiple of 4"):
        ranks[0].rows(6)
    assert ranks[2].device("cuda") == torch.device("cuda", 2) and ranks[2].device("cpu") == torch.device("cpu")


def test_a_share_of_the_batch_is_those_rows_of_the_whole(data):
    lists = prepare_clips([load_sample("walk"), load_sample("jump")])
    for clips in (lists, PreparedClips(data, "train")):
        whole = sample_batch(clips, 8, 16, torch.Generator().manual_seed(5))
        part = sample_batch(clips, 8, 16, torch.Generator().manual_seed(5), rows=slice(4, 8))
        assert torch.equal(part, whole[4:8])


def test_rank_generator_is_a_function_of_seed_step_rank():
    draw = lambda *a: torch.rand(3, generator=distributed.rank_generator(*a))  # noqa: E731
    assert torch.equal(draw(0, 5, 1), draw(0, 5, 1))
    assert not torch.equal(draw(0, 5, 1), draw(0, 5, 0)) and not torch.equal(draw(0, 5, 1), draw(0, 6, 1))


def test_no_torchrun_no_group(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert distributed.init_from_env("cpu") is None and distributed.context() is None


def _torchrun() -> list[str]:
    exe = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    return [exe] if exe else [sys.executable, "-m", "torch.distributed.run"]


@pytest.mark.full
def test_two_gloo_processes_match_one_process(data, tmp_path, capsys):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("WORLD_SIZE", None)
    ddp = tmp_path / "ddp.pt"
    r = subprocess.run([*_torchrun(), "--standalone", "--nproc_per_node=2", "-m", "lab", "train", "--data", str(data),
                        *TRAIN, "--out", str(ddp)], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count("wrote ") == 1 and "in 2 processes" in r.stdout  # rank 0 alone prints and writes

    single = tmp_path / "single.pt"
    assert main(["train", "--data", str(data), *TRAIN, "--out", str(single)]) == 0
    capsys.readouterr()
    h2 = torch.load(ddp, weights_only=True)["history"]
    h1 = torch.load(single, weights_only=True)["history"]
    for k in ("loss", "rec", "kl", "grad_norm"):  # 4 steps: the later ones start from the updated weights
        a, b = np.array(h1[k]), np.array(h2[k])
        assert len(a) == 4 and np.allclose(a, b, rtol=1e-5, atol=0), (k, a, b)
    assert np.abs(np.diff(h1["loss"])).min() > 1e-3 * abs(h1["loss"][0])  # the steps differ: a real comparison


RESUME_SCRIPT = textwrap.dedent("""
    import json, sys
    import torch
    from lab import distributed
    from lab.models import TwoStreamVRNN, VRNNConfig
    from lab.data.prepare import PreparedClips
    from lab.train import TrainConfig, train

    data, out = sys.argv[1], sys.argv[2]
    torch.set_num_threads(1)
    ctx = distributed.init_from_env("cpu")
    mcfg = VRNNConfig(trans_embed=8, pose_embed=16, trans_hidden=16, pose_hidden=32, trans_latent=4, pose_latent=8,
                      posterior_sees_next=True, decoder_sees_frame=True)
    mcfg.floor_height = True
    cfg = TrainConfig(steps=6, batch_size=8, seq_len=16, lambda_vp=0.0, own_rollout=0.5)
    clips = PreparedClips(data, "train", floor_height=True)
    torch.manual_seed(0)
    whole = train(TwoStreamVRNN(mcfg), clips, cfg, progress=False).history
    torch.manual_seed(0)
    part = train(TwoStreamVRNN(mcfg), clips, cfg, progress=False, until=3)
    if ctx.main:
        part.save(out + ".pt")
    torch.distributed.barrier()
    torch.manual_seed(1)  # the weights come from the checkpoint
    resumed = train(TwoStreamVRNN(mcfg), clips, cfg, progress=False, resume=out + ".pt").history
    if ctx.main:
        json.dump({"whole": whole, "resumed": resumed, "world": ctx.world_size}, open(out + ".json", "w"))
    distributed.close()
""")


@pytest.mark.full
def test_a_resumed_two_process_run_continues_exactly(data, tmp_path):
    """Own rollouts draw per rank from rank_generator(seed, step, rank): nothing to restore."""
    script = tmp_path / "resume.py"
    script.write_text(RESUME_SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([*_torchrun(), "--standalone", "--nproc_per_node=2", str(script), str(data),
                        str(tmp_path / "r")], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["world"] == 2 and len(out["whole"]["loss"]) == 6
    assert out["resumed"] == out["whole"]
