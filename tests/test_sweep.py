"""Sweeps: variants x seeds, trained once, resumable, each run measured as Table III and summarised
as mean and 95% interval over seeds; the results folder `legged-fault report` writes from one."""

import json
import math
import shutil
import statistics

import pytest
import torch
import yaml
from tensordict import TensorDict

from legged_fault import cli
from legged_fault.metrics import mean_ci95
from legged_fault.report import POLICY_KEYS, evaluated_runs, read_record, readme
from legged_fault.runners.policy_io import layout_policy, read_policy_checkpoint
from legged_fault.sweep import final_metrics
from tests.test_eval import png_size

# the Table III protocol cut to a few robots, a fraction of a second and two columns of each kind
SMALL_EVAL = {"num_envs": 2, "seconds": 0.2, "terrain": "flat", "overrides": ["sim.threads=1"],
              "scenarios": ["none", "FL_calf:locked", "FR_calf:locked", "RL_hip:weakened", "RR_hip:weakened"]}


def test_mean_ci95_by_the_formula():
    mean, half = mean_ci95([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert math.isnan(mean_ci95([5.0])[1])


def write_sweep(tmp_path, variants, eval_options=None, seeds_by_variant=None):
    spec = {
        "max_iterations": 1,
        "task": {"sim": {"num_envs": 16, "threads": 1}, "terrain": {"preset": "flat"}, "episode_length": 0.1},
        "algorithm": {"num_steps_per_env": 8, "model": {"actor_hidden_dims": [32], "critic_hidden_dims": [32]}},
        "sweep": {"variants": variants, "seeds": [0, 1], "out": str(tmp_path / "sweep"),
                  "eval": SMALL_EVAL if eval_options is None else eval_options},
    }
    if seeds_by_variant is not None:
        spec["sweep"]["seeds_by_variant"] = seeds_by_variant
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """(the sweep file, its folder): two variants, one with f_t and one without, on two seeds."""
    tmp = tmp_path_factory.mktemp("sweep")
    path = write_sweep(tmp, ["dreamflex", "no_fault_vector"])
    assert cli.main(["sweep", str(path)]) == 0
    return path, tmp / "sweep"


def test_sweep_trains_measures_and_summarises_every_run(tiny_sweep):
    _, out = tiny_sweep
    reports = {}
    for variant in ("dreamflex", "no_fault_vector"):
        for seed in (0, 1):
            run = out / variant / f"seed_{seed}"
            assert (run / "model_0.pt").is_file()
            report = json.loads((run / "ate.json").read_text())
            assert report["checkpoint"] == str(run / "model_0.pt") and report["variant"] == variant
            assert [s["name"] for s in report["scenarios"]] == SMALL_EVAL["scenarios"]
            assert report["protocol"]["num_envs"] == 2 and report["protocol"]["overrides"] == ["sim.threads=1"]
            reports[variant, seed] = {s["name"]: s for s in report["scenarios"]}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"dreamflex", "no_fault_vector"}
    row = summary["dreamflex"]
    assert row["seeds"] == [0, 1] and row["iterations"] == [0, 0]
    calves = [statistics.fmean(reports["dreamflex", s][f"{leg}_calf:locked"]["ate"] for leg in ("FL", "FR"))
              for s in (0, 1)]
    mean, half = mean_ci95(calves)
    assert row["ate"]["locked front calf"] == pytest.approx({"mean": mean, "ci95": half})
    weakened = [statistics.fmean(reports["dreamflex", s][f"{leg}_hip:weakened"]["survival"] for leg in ("RL", "RR"))
                for s in (0, 1)]
    assert row["survival"]["weakened mean"]["mean"] == pytest.approx(statistics.fmean(weakened))
    assert "locked rear hip" not in row["ate"]  # not run: no column
    assert "fault_f1" in row and "fault_f1" not in summary["no_fault_vector"]
    assert math.isfinite(row["training"]["lin_vel_error"]["mean"])
    table = (out / "summary.md").read_text()
    assert "| dreamflex | 2 |" in table and "### ATE while up (m/s)" in table and "### fault F1" in table


def test_a_finished_sweep_trains_and_measures_nothing_again(tiny_sweep, capsys):
    path, out = tiny_sweep
    model, ate = out / "dreamflex" / "seed_0" / "model_0.pt", out / "dreamflex" / "seed_0" / "ate.json"
    before = model.stat().st_mtime_ns, ate.stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(["sweep", str(path)]) == 0
    err = capsys.readouterr().err
    assert "dreamflex seed 0: done" in err and f"{ate} measured model_0.pt" in err
    assert (model.stat().st_mtime_ns, ate.stat().st_mtime_ns) == before
    # an ate.json of another checkpoint (the run trained on after it) is measured again
    stale = out / "no_fault_vector" / "seed_1" / "ate.json"
    stale.write_text(json.dumps(json.loads(stale.read_text()) | {"checkpoint": "elsewhere/model_7.pt"}))
    assert cli.main(["sweep", str(path)]) == 0
    assert json.loads(stale.read_text())["checkpoint"] == str(stale.parent / "model_0.pt")
    assert f"eval ate of {stale.parent / 'model_0.pt'}" in capsys.readouterr().err


def test_report_writes_the_results_folder(tiny_sweep, tmp_path):
    _, out = tiny_sweep
    results = tmp_path / "results"
    assert cli.main(["report", str(out), "--out", str(results)]) == 0
    data = json.loads((results / "ate_dreamflex.json").read_text())
    seeds = [json.loads((out / "dreamflex" / f"seed_{s}" / "ate.json").read_text()) for s in (0, 1)]
    assert data["seeds"] == [{"seed": s, **report} for s, report in zip((0, 1), seeds)]
    mean, half = mean_ci95([r["mean_ate"] for r in seeds])
    assert (data["mean_ate"], data["mean_ate_ci95"]) == pytest.approx((mean, half))
    assert data["recipe"]["num_envs"] == 16 and data["recipe"]["max_iterations"] == 1
    for variant in ("dreamflex", "no_fault_vector"):
        original = read_policy_checkpoint(str(out / variant / "seed_0" / "model_0.pt"))
        slim = read_policy_checkpoint(str(results / variant / "model.pt"))
        assert set(slim) == {*POLICY_KEYS, "actor_state_dict"} and "optimizer_state_dict" in original
        batch = TensorDict({group: torch.randn(3, size) for group, size in slim["obs_layout"].items()}, batch_size=[3])
        torch.testing.assert_close(layout_policy(slim).act(batch), layout_policy(original).act(batch))
        assert ((results / variant / "config.yaml").read_text()
                == (out / variant / "seed_0" / "config.yaml").read_text())
        for fault in ("FR_calf_locked", "RR_thigh_weakened"):
            transition = json.loads((results / f"transition_{variant}_{fault}.json").read_text())
            assert transition["checkpoint"] == str(out / variant / "seed_0" / "model_0.pt")
            assert png_size(results / f"transition_{variant}_{fault}.png")[1] > 600
    width, height = png_size(results / "curves.png")
    assert width > height > 300
    assert "| dreamflex | 2 |" in (results / "summary.md").read_text()
    text = (results / "README.md").read_text()
    assert text == readme(results)
    assert "| DreamFLEX vs DreamFLEX w/o joint fault vector | locked mean |" in text
    assert "not Table III's protocol: num_envs 2, not 100" in text


def test_report_publishes_a_run_without_its_training_log_in_the_tables_alone(tiny_sweep, tmp_path, capsys):
    _, out = tiny_sweep
    copied = tmp_path / "sweep"
    shutil.copytree(out, copied)
    lost = copied / "no_fault_vector" / "seed_1"
    for events in lost.glob("events.out.tfevents*"):
        events.unlink()
    results = tmp_path / "results"
    assert cli.main(["report", str(copied), "--out", str(results)]) == 0
    printed = capsys.readouterr()
    assert f"{lost} holds no training log" in printed.err and "plot curves: 3 runs in 2 lines" in printed.out
    data = json.loads((results / "ate_no_fault_vector.json").read_text())
    assert [s["seed"] for s in data["seeds"]] == [0, 1] and data["logged_seeds"] == [0]
    assert json.loads((results / "ate_dreamflex.json").read_text())["logged_seeds"] == [0, 1]
    row = json.loads((results / "summary.json").read_text())["no_fault_vector"]
    assert row["seeds"] == [0, 1] and row["ate"]["mean"]["ci95"] is not None  # both seeds in the tables
    alone = final_metrics(copied / "no_fault_vector" / "seed_0")["lin_vel_error"]
    assert row["training"]["lin_vel_error"] == {"mean": pytest.approx(alone), "ci95": None}
    text = (results / "README.md").read_text()
    assert text == readme(results) and "![learning curves](curves.png)" in text
    assert "in the tables but not in the curves: `no_fault_vector` seed 1." in text
    # the commands name the copied folder, not the one the runs were measured in
    assert f"--checkpoint {lost}/model_0.pt" in text and f"--json {lost}/ate.json" in text and str(out) not in text


@pytest.mark.parametrize("eval_options, words", [
    ({"envs": 2}, ["sweep.eval: unknown key 'envs'", "num_envs"]),
    ({"num_envs": "two"}, ["sweep.eval.num_envs: expected an integer"]),
    ({"scenarios": ["FR_kalf:locked"]}, ["sweep.eval:", "unknown joint", "FR_calf"]),
    ({"terrain": "moon"}, ["sweep.eval:", "moon", "fractal"]),
    ({"true_inputs": "fault"}, ["unknown key 'true_inputs'"]),
])
def test_bad_eval_options_fail_before_training(tmp_path, capsys, eval_options, words):
    path = write_sweep(tmp_path, ["dreamflex"], eval_options)
    assert cli.main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("legged-fault: error: "), err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "sweep").exists()


def test_a_variant_with_seeds_of_its_own_trains_those_after_every_first_seed(tmp_path, capsys):
    path = write_sweep(tmp_path, ["dreamflex", "oracle"], {**SMALL_EVAL, "scenarios": ["none"]}, {"oracle": [0]})
    assert cli.main(["sweep", str(path)]) == 0
    order = [line.split(": ")[1] for line in capsys.readouterr().err.splitlines() if "iterations left" in line]
    assert order == ["dreamflex seed 0", "oracle seed 0", "dreamflex seed 1"]
    out = tmp_path / "sweep"
    assert not (out / "oracle" / "seed_1").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["oracle"]["seeds"] == [0] and summary["dreamflex"]["seeds"] == [0, 1]
    assert json.loads((out / "sweep.json").read_text())["seeds"] == {"dreamflex": [0, 1], "oracle": [0]}


@pytest.mark.parametrize("seeds_by_variant, words", [
    ({"kim": [0]}, ["sweep.seeds_by_variant maps some of sweep.variants (dreamflex)", "'kim'"]),
    ({"dreamflex": 0}, ["sweep.seeds_by_variant.dreamflex must be a list of integers, got 0"]),
])
def test_bad_seeds_by_variant_fail_before_training(tmp_path, capsys, seeds_by_variant, words):
    path = write_sweep(tmp_path, ["dreamflex"], seeds_by_variant=seeds_by_variant)
    assert cli.main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "sweep").exists()


def test_sweep_with_an_unknown_variant_fails_before_training(tmp_path, capsys):
    path = write_sweep(tmp_path, ["dreamflex", "dreamwaq"])
    assert cli.main(["sweep", str(path)]) == 2
    assert "unknown variant 'dreamwaq'" in capsys.readouterr().err
    assert not (tmp_path / "sweep").exists()


def test_a_run_copied_into_the_wrong_place_is_refused_before_training(tmp_path, capsys):
    path = write_sweep(tmp_path, ["dreamflex"])
    misplaced = tmp_path / "sweep" / "dreamflex" / "seed_1"
    misplaced.mkdir(parents=True)
    (misplaced / "config.yaml").write_text(yaml.safe_dump({"variant": "dreamflex", "seed": 0}))
    assert cli.main(["sweep", str(path)]) == 2
    assert "holds a run of variant 'dreamflex', seed 0" in capsys.readouterr().err
    assert not list((tmp_path / "sweep").rglob("model_*.pt"))


def test_report_of_a_folder_no_sweep_wrote_is_one_line(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "results")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a folder of `legged-fault sweep`" in err
    assert not (tmp_path / "results").exists()


def test_report_reads_a_record_of_one_seed_list_for_every_variant(tiny_sweep):
    _, out = tiny_sweep
    record = read_record(out) | {"seeds": [0, 1]}
    assert evaluated_runs(out, record) == {"dreamflex": [0, 1], "no_fault_vector": [0, 1]}
