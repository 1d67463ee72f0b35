"""A checkpoint of training format 1 (before FiLM learnt from PPO, five history frames), written by
that code (tests/data/format1_run): it still loads for every command that reads a policy, and a
resume of it is refused in one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from legged_fault import cli
from legged_fault.envs.robot import GO1_XML

RUN = Path(__file__).parent / "data" / "format1_run"
CKPT = str(RUN / "model_1.pt")
pytestmark = pytest.mark.filterwarnings("ignore:.*torch.jit.*:DeprecationWarning")
SMALL = ["--set", "sim.threads=1", "--seconds", "0.2"]


def test_it_evaluates_with_its_own_five_frames(tmp_path):
    out = tmp_path / "ate.json"
    argv = ["eval", "ate", "--checkpoint", CKPT, "--num-envs", "2", "--scenario", "FR_calf:locked", "--json", str(out),
            "--terrain", "flat", *SMALL]
    assert cli.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["variant"] == "dreamflex" and report["scenarios"][0]["ate"] is not None


def test_it_rolls_out_plays_and_exports(tmp_path):
    assert cli.main(["rollout", "--policy", CKPT, "--out", str(tmp_path / "r.npz"), *SMALL]) == 0
    assert np.load(tmp_path / "r.npz")["fault_estimate"].shape == (10, 1, 12)
    assert cli.main(["play", "--checkpoint", CKPT, "--rerun", str(tmp_path / "p.rrd"), *SMALL]) == 0
    assert (tmp_path / "p.rrd").stat().st_size > 0
    assert cli.main(["export", "--checkpoint", CKPT, "--format", "onnx", "--out", str(tmp_path / "x")]) == 0
    assert json.loads((tmp_path / "x" / "policy.json").read_text())["input"]["frames"] == 5


def test_its_resume_is_refused_in_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(RUN, run)
    config = run / "config.yaml"  # it names the model file where it was written
    config.write_text(config.read_text().replace("/tmp/oldtree/resources/robots/go1/go1.xml", str(GO1_XML)))
    assert cli.main(["train", "--log-dir", str(run), "--resume", "--max-iterations", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "training format 1" in err and "cannot be resumed" in err
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_1.pt"]
