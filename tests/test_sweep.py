"""Sweeps: variants x seeds, resumable, summarised as mean and 95% interval over seeds."""

import json
import math

import pytest
import yaml

from legged_fault import cli
from legged_fault.sweep import mean_ci95


def test_mean_ci95_by_the_formula():
    mean, half = mean_ci95([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert math.isnan(mean_ci95([5.0])[1])


def write_sweep(tmp_path, variants):
    spec = {
        "max_iterations": 1,
        "task": {"sim": {"num_envs": 16, "threads": 1}, "terrain": {"preset": "flat"}, "episode_length": 0.1},
        "algorithm": {"num_steps_per_env": 8, "model": {"actor_hidden_dims": [32], "critic_hidden_dims": [32]}},
        "sweep": {"variants": variants, "seeds": [0, 1], "out": str(tmp_path / "sweep")},
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_sweep_trains_every_run_once_and_summarises(tmp_path, capsys):
    path = write_sweep(tmp_path, ["dreamflex", "oracle"])
    assert cli.main(["sweep", str(path)]) == 0
    out = tmp_path / "sweep"
    for variant in ("dreamflex", "oracle"):
        for seed in (0, 1):
            assert (out / variant / f"seed_{seed}" / "model_0.pt").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"dreamflex", "oracle"}
    assert "fault_f1" in summary["dreamflex"] and "fault_f1" not in summary["oracle"]
    lin = summary["dreamflex"]["lin_vel_error"]
    assert math.isfinite(lin["mean"]) and math.isfinite(lin["ci95"])
    assert "| dreamflex |" in (out / "summary.md").read_text()
    before = (out / "dreamflex" / "seed_0" / "model_0.pt").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(["sweep", str(path)]) == 0  # finished runs are not trained again
    assert "dreamflex seed 0: done" in capsys.readouterr().err
    assert (out / "dreamflex" / "seed_0" / "model_0.pt").stat().st_mtime_ns == before


def test_sweep_with_an_unknown_variant_fails_before_training(tmp_path, capsys):
    path = write_sweep(tmp_path, ["dreamflex", "dreamwaq"])
    assert cli.main(["sweep", str(path)]) == 2
    assert "unknown variant 'dreamwaq'" in capsys.readouterr().err
    assert not (tmp_path / "sweep").exists()
