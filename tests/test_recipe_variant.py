"""``benchmarks/recipe_variant.py``: a variant of the shipped recipe trained, written, measured
again from its checkpoint with the same figures; bad overrides refused with the reason."""

import importlib.util
import re
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("recipe_variant", ROOT / "benchmarks" / "recipe_variant.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _one_step(text: str) -> str:
    return re.search(r"one-step \(validation-subject windows of 32 frames\): model e_rec ([0-9.]+)", text).group(1)


def test_train_write_and_measure_again(script, tmp_path, capsys):
    out = tmp_path / "v.pt"
    assert script.main(["--model", '{"residual": "alpha", "alpha": 0.9}', "--train", '{"steps": 2, "batch_size": 4}',
                        "--seeds", "2", "--minutes", "0.05", "--no-progress", "--out", str(out)]) == 0
    first = capsys.readouterr().out
    assert "trained 2 steps" in first and "residual='alpha'" in first and f"wrote {out}" in first
    assert "copy last frame e_rec 0.0145" in first and "constant velocity e_rec 0.0059" in first
    assert re.search(r"the decoder given the posterior's code of the true next frame: e_rec [0-9.]+ / [0-9.]+ m", first)
    assert len(re.findall(r"^\s+\d+ +\S+ +\S+ .* speed .* fails ", first, re.M)) == 2
    assert re.search(r"plausible \d/2; most failed .*; >= 2 categories in \d/2", first)
    assert script.main(["--checkpoint", str(out), "--seeds", "1", "--minutes", "0.05"]) == 0
    again = capsys.readouterr().out
    assert _one_step(again) == _one_step(first)  # the checkpoint is the model that was measured
    # --timescale refits the checkpoint's prior process on train's windows: phi -> phi^(1/k), weights kept
    from lab.models import load_checkpoint
    from lab.models.latent_process import PHI_MAX

    model = load_checkpoint(out)
    phi, weights = model.z_phi.clone(), {k: v.clone() for k, v in model.state_dict().items() if not k.startswith("z_")}
    script.refit_with_timescale(model, model.config.prior_timescale)  # the shipped recipe's, which the run kept
    assert torch.allclose(model.z_phi, phi, atol=1e-6)  # the same windows as train's own fit
    script.refit_with_timescale(model, 1.0)
    own = model.z_phi.clone()  # the process at the codes' own timescale
    script.refit_with_timescale(model, 4.0)
    assert model.config.prior_timescale == 4.0 and torch.allclose(
        model.z_phi, (own.clamp_max(PHI_MAX) ** 0.25).clamp_max(PHI_MAX), atol=1e-5)
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in weights.items())
    assert script.main(["--checkpoint", str(out), "--timescale", "4", "--seeds", "1", "--minutes", "0.05"]) == 0
    assert "refitted the prior process with prior_timescale 4" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="prior_timescale must be a number >= 1"):
        script.main(["--checkpoint", str(out), "--timescale", "0.5"])


@pytest.mark.parametrize("args, message", [
    (["--model", "x"], "--model is not JSON"),
    (["--train", '{"stesp": 3}'], "unknown: ['stesp']"),
    (["--model", '{"residual": "nope"}'], "VRNNConfig.residual must be one of"),
    (["--checkpoint", "/nonexistent/v.pt"], "no such checkpoint"),
    (["--timescale", "4"], "--timescale refits a --checkpoint"),
])
def test_bad_input_is_named(script, args, message):
    with pytest.raises(SystemExit, match=re.escape(message)):
        script.main(args)
