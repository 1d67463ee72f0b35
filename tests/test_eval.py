"""The evaluation commands on a tiny checkpoint: ATE tables, the transition figure, learning curves,
the rerun recording, and bad input."""

import json
import math
import struct

import numpy as np
import pytest
import rerun as rr
import torch
from torch.utils.tensorboard import SummaryWriter

from legged_fault import cli
from legged_fault.config import ConfigError
from legged_fault.envs.faults import parse_scenario
from legged_fault.envs.robot import JOINT_NAMES
from legged_fault.envs.terrain import TerrainCfg
from legged_fault.evaluation.ate import DEFAULT_SCENARIOS, ate_task
from legged_fault.evaluation.curves import group_runs, mean_band
from legged_fault.evaluation.protocol import rollout_checkpoint
from legged_fault.evaluation.transition import transition_metrics, until_fall
from legged_fault.rollout import build_env, joint_ranges
from legged_fault.runners.policy_io import history_frames, layout_policy, read_policy_checkpoint
from legged_fault.tb_logs import read_scalars
from tests.task_helpers import task_cfg

ONE_THREAD = ["--set", "sim.threads=1"]
# the fractal preset cut down to one row of tiles: the real heightfield, a fraction of the build time
SMALL_FRACTAL = ["--terrain", "fractal", "--set", "terrain.num_levels=1", "--set", "terrain.num_columns=2",
                 "--set", "terrain.border=1"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_ate_reports_all_25_scenarios(tmp_path, tiny_checkpoint, capsys):
    out, md = tmp_path / "ate.json", tmp_path / "ate.md"
    argv = ["eval", "ate", "--checkpoint", str(tiny_checkpoint), "--num-envs", "4", "--seconds", "0.2",
            "--json", str(out), "--markdown", str(md), *ONE_THREAD, *SMALL_FRACTAL]
    assert cli.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["variant"] == "dreamflex" and report["checkpoint"] == str(tiny_checkpoint)
    assert [s["name"] for s in report["scenarios"]] == list(DEFAULT_SCENARIOS)
    assert math.isfinite(report["mean_ate"])
    for s in report["scenarios"]:
        assert {"name", "joint", "kind", "ate", "ate_ci95", "ate_alive", "ate_alive_ci95", "survival", "fault_f1",
                "fault_exact"} <= s.keys()
        assert s["survival"] < 1 or s["ate_alive"] == s["ate"]
        assert s["ate"] >= 0 and math.isfinite(s["ate_ci95"]) and 0 <= s["survival"] <= 1
        assert math.isfinite(s["fault_exact"]) and math.isfinite(s["false_positive_rate"])
        if s["kind"] == "none":
            assert s["joint"] is None and s["fault_f1"] is None  # no failed joint: F1 is undefined
        else:
            assert s["name"] == f"{s['joint']}:{s['kind']}" and 0 <= s["fault_f1"] <= 1
    table = md.read_text()
    assert table == capsys.readouterr().out.strip() + "\n"
    assert "locked front calf" in table and "weakened rear hip" in table
    assert sum(line.startswith("| FR_calf:") for line in table.splitlines()) == 2


def test_scenario_blocks_start_alike_and_the_table_repeats_with_the_seed(tmp_path, tiny_checkpoint):
    # robots of the same scenario in two blocks move identically without observation noise: the
    # same spawn spots, headings and physics; a weakened motor's block moves otherwise
    cfg = task_cfg(3, nominal=False, terrain=TerrainCfg(preset="fractal", num_levels=2, num_columns=3, border=1))
    cfg.observations.noise, cfg.max_init_level = False, 1
    specs = [["none"], ["none"], ["FR_thigh:weakened:0.0"]]
    env = build_env(cfg, [parse_scenario(s, 0.0, joint_ranges(cfg.sim.robot)) for s in specs], (1.0, 0.0, 0.0))
    assert env.num_envs == 9 and env.faults.vector[6:, 4].eq(1).all() and not env.faults.vector[:6].any()
    for _ in range(10):
        env.step(torch.full((9, 12), 0.3))
    qpos = env.sim.qpos
    torch.testing.assert_close(qpos[:3], qpos[3:6], rtol=0, atol=0)
    assert len({tuple(q[:2].tolist()) for q in qpos[:3]}) == 3  # three robots, three spawn spots
    assert not torch.allclose(qpos[:3, 7:], qpos[6:, 7:], atol=1e-3)
    reports = []
    for i in range(2):
        out = tmp_path / f"ate_{i}.json"
        argv = ["eval", "ate", "--checkpoint", str(tiny_checkpoint), "--num-envs", "3", "--seconds", "0.2",
                "--scenario", "none", "--scenario", "RR_calf:weakened", "--json", str(out), *ONE_THREAD, *SMALL_FRACTAL]
        assert cli.main(argv) == 0
        reports.append(json.loads(out.read_text()))
    assert reports[0]["scenarios"] == reports[1]["scenarios"]
    assert reports[0]["scenarios"][0]["ate"] != reports[0]["scenarios"][1]["ate"]


def test_ate_with_the_true_fault_vector_fed_to_the_policy(tmp_path, tiny_checkpoint, capsys):
    out = tmp_path / "ate.json"
    argv = ["eval", "ate", "--checkpoint", str(tiny_checkpoint), "--num-envs", "4", "--seconds", "0.2",
            "--scenario", "FR_calf:locked", "--true-inputs", "fault", "--json", str(out), *ONE_THREAD, *SMALL_FRACTAL]
    assert cli.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["protocol"]["true_inputs"] == ["fault"]
    assert "the policy fed the true fault instead of its estimates" in capsys.readouterr().out
    assert 0 <= report["scenarios"][0]["fault_f1"] <= 1  # the scores stay the estimator's


def test_the_faults_set_in_mid_walk_with_the_onset(tmp_path, tiny_checkpoint):
    ckpt = read_policy_checkpoint(str(tiny_checkpoint))
    cfg, _, parsed = ate_task(history_frames(ckpt), 3, "flat", 0.4, 0, ["sim.threads=1", "observations.noise=false"],
                              ["none", "RR_thigh:weakened"], onset=0.2)
    _, (healthy, limp) = rollout_checkpoint(str(tiny_checkpoint), ckpt, cfg, parsed, (1.0, 0.0, 0.0), 0.4)
    before = healthy["time"] < 0.2 + 0.01  # the steps up to the onset (0.02 s each)
    thigh = JOINT_NAMES.index("RR_thigh")
    assert not limp["fault"][before].any() and limp["fault"][~before][:, :, thigh].all()
    # the same walk until then (up to float32 rounding of the batched policy), no thigh torque after
    np.testing.assert_allclose(healthy["joint_pos"][before], limp["joint_pos"][before], rtol=0, atol=1e-5)
    after = healthy["time"] > 0.2 + 0.03  # a fault sets in as a step ends: its physics from the next step on
    assert np.abs(healthy["joint_torque"][after][:, :, thigh]).mean() > 0.1
    assert np.abs(limp["joint_torque"][after][:, :, thigh]).max() < 1e-6
    out = tmp_path / "ate.json"
    assert cli.main(["eval", "ate", "--checkpoint", str(tiny_checkpoint), "--num-envs", "2", "--seconds", "0.2",
                     "--scenario", "FL_calf:weakened", "--fault-onset", "0.1", "--json", str(out), *ONE_THREAD,
                     "--terrain", "flat"]) == 0
    report = json.loads(out.read_text())
    assert report["protocol"]["onset"] == 0.1 and "the onset at 0.1 s" in report["protocol"]["fault_window"]


@pytest.mark.parametrize("variant, names, words", [
    ("no_fault_vector", ("fault",), ["'fault'", "no_fault_vector", "allowed: lin_vel"]),
    ("oracle", ("lin_vel",), ["'lin_vel'", "oracle", "estimates nothing"]),
])
def test_true_inputs_a_variant_does_not_estimate_are_refused(tiny_run, variant, names, words):
    with pytest.raises(ConfigError) as error:
        layout_policy(read_policy_checkpoint(str(tiny_run(variant))), names)
    for word in words:
        assert word in str(error.value), (word, str(error.value))


def test_transition_writes_a_figure_and_its_numbers(tmp_path, tiny_checkpoint):
    fig, out = tmp_path / "transition.png", tmp_path / "transition.json"
    argv = ["eval", "transition", "--checkpoint", str(tiny_checkpoint), "--out", str(fig), "--json", str(out),
            "--seconds", "2.0", "--onset", "1.4", *ONE_THREAD]
    assert cli.main(argv) == 0
    width, height = png_size(fig)
    assert width > 600 and height > 600
    result = json.loads(out.read_text())
    assert result["fault"] == "FR_calf:locked" and result["onset"] == 1.4
    assert result["detection_latency"] is None or 0 <= result["detection_latency"] <= 0.6
    for key in ("tracking_error_before", "tracking_error_after", "lin_vel_estimate_error_after"):
        assert result[key] is None or math.isfinite(result[key])


def test_transition_numbers_on_a_synthetic_run_that_falls():
    steps, fr_calf = 250, 5  # 5 s at 50 Hz, the fault at 2 s, detected at 2.5 s, a fall at 4 s
    time = np.arange(1, steps + 1) * 0.02
    arrays = {"time": time, "done": np.zeros((steps, 1), bool), "command": np.tile([0.7, 0.0, 0.0], (steps, 1, 1)),
              "base_lin_vel": np.tile([0.6, 0.0, 0.0], (steps, 1, 1)), "fault_estimate": np.zeros((steps, 1, 12))}
    arrays["base_lin_vel"][time > 2.0 - 1e-9, 0, 0] = 0.4  # slower once the joint has failed
    arrays["fault_estimate"][time > 2.5 - 1e-9, 0, fr_calf] = 0.9
    arrays["done"][199, 0] = True  # falls in the step ending at 4.0 s; what follows is a respawn
    arrays["base_lin_vel"][199:] = 5.0
    kept, fell_at = until_fall(arrays)
    assert fell_at == pytest.approx(4.0) and len(kept["time"]) == 199
    result = transition_metrics(kept, fr_calf, 2.0)
    assert result["detection_latency"] == pytest.approx(0.5)
    assert result["tracking_error_before"] == pytest.approx(0.1)  # from 1 s (the start-up) to the onset
    assert result["tracking_error_after"] == pytest.approx(0.3)  # the respawn's speed never counts
    assert result["estimates_fault"]
    del kept["fault_estimate"]  # a variant without f_t (no_fault_vector): no latency, and the reason kept
    assert transition_metrics(kept, fr_calf, 2.0) == result | {"estimates_fault": False, "detection_latency": None}


def test_learning_curves_of_several_runs(tmp_path, tiny_checkpoint):
    other = tmp_path / "other_run"  # a second run, written as rsl-rl writes its scalars
    with SummaryWriter(str(other)) as writer:
        for it in range(5):
            writer.add_scalar("Episode_Reward/track_lin_vel", 0.1 * it, it)
            writer.add_scalar("Curriculum/terrain_level", 0.5 * it, it)
            writer.add_scalar("Train/mean_reward", it, it)
    fig = tmp_path / "curves.png"
    assert cli.main(["plot", "curves", str(tiny_checkpoint.parent), str(other), "--out", str(fig)]) == 0
    width, height = png_size(fig)
    assert width > height > 300


def write_run(folder, variant, track):
    """A run folder as `legged-fault train` leaves it: its config and its scalars, track[it] per iteration."""
    folder.mkdir()
    (folder / "config.yaml").write_text(f"variant: {variant}\n")
    with SummaryWriter(str(folder)) as writer:
        for it, value in enumerate(track):
            writer.add_scalar("Episode_Reward/track_lin_vel", value, it)
    return str(folder)


def test_learning_curves_by_variant_are_a_mean_in_a_band_over_seeds(tmp_path, capsys):
    runs = [write_run(tmp_path / "a0", "dreamflex", [0.1, 0.2, 0.3]),
            write_run(tmp_path / "a1", "dreamflex", [0.3, 0.4]), write_run(tmp_path / "b0", "oracle", [0.5, 0.6, 0.7])]
    groups = group_runs(runs, by_variant=True)
    assert groups == {"dreamflex (2 runs)": runs[:2], "oracle (1 run)": runs[2:]}
    iterations, means, lows, highs = mean_band([read_scalars(r) for r in runs[:2]], "Episode_Reward/track_lin_vel")
    assert iterations == [0, 1] and means == pytest.approx([0.2, 0.3])  # where both seeds logged
    assert lows == pytest.approx([0.1, 0.2]) and highs == pytest.approx([0.3, 0.4])  # the seeds' spread
    assert mean_band([read_scalars(runs[2])], "Curriculum/terrain_level") is None
    fig = tmp_path / "curves.png"
    assert cli.main(["plot", "curves", *runs, "--out", str(fig), "--by-variant"]) == 0
    assert png_size(fig)[0] > 600 and "3 runs in 2 lines" in capsys.readouterr().out
    (tmp_path / "b0" / "config.yaml").unlink()
    assert cli.main(["plot", "curves", *runs, "--out", str(fig), "--by-variant"]) == 2
    assert "has no config.yaml naming its variant" in capsys.readouterr().err


def test_learning_curves_of_chosen_tags_one_panel_each(tmp_path, capsys):
    runs = [write_run(tmp_path / "a0", "dreamflex", [0.1, 0.2, 0.3]), write_run(tmp_path / "b0", "oracle", [0.5])]
    one, two = tmp_path / "one.png", tmp_path / "two.png"
    assert cli.main(["plot", "curves", *runs, "--out", str(one), "--tag", "Episode_Reward/track_lin_vel"]) == 0
    assert cli.main(["plot", "curves", *runs, "--out", str(two), "--tag", "Episode_Reward/track_lin_vel",
                     "--tag", "Curriculum/terrain_level"]) == 0
    assert png_size(two)[0] > 1.7 * png_size(one)[0]  # a panel per tag
    capsys.readouterr()
    assert cli.main(["plot", "curves", *runs, "--out", str(one), "--tag", "Curriculum/fault_k_low"]) == 2
    err = capsys.readouterr().err
    assert "logged none of Curriculum/fault_k_low" in err and "Episode_Reward/track_lin_vel" in err


def test_play_records_an_rrd_that_rerun_reads(tmp_path, tiny_checkpoint):
    path = tmp_path / "play.rrd"
    argv = ["play", "--checkpoint", str(tiny_checkpoint), "--rerun", str(path), "--num-envs", "2", "--seconds", "0.5",
            "--fault", "FR_calf:locked", *ONE_THREAD, *SMALL_FRACTAL]
    assert cli.main(argv) == 0
    assert path.stat().st_size < 2_000_000
    chunks = list(rr.chunk.RrdReader(path).stream())
    entities = {c.entity_path for c in chunks}
    bodies = ["trunk"] + [f"{leg}_{part}" for leg in ("FL", "FR", "RL", "RR") for part in ("hip", "thigh", "calf")]
    for robot in ("robot_0", "robot_1"):
        assert {f"/world/{robot}/{body}" for body in bodies} <= entities
        assert {f"/plots/{robot}/{name}" for name in ("velocity", "foot_contact_force", "fault/true",
                                                      "fault/estimate")} <= entities
    assert "/world/terrain" in entities
    assert any(e.startswith("/world/robot_0/FR_calf/geom_") for e in entities)  # the shapes drawn
    poses = [c for c in chunks if c.entity_path == "/world/robot_1/RR_calf" and not c.is_static]
    assert sum(c.num_rows for c in poses) == 25 and {"step", "sim_time"} <= set(poses[0].timeline_names)


@pytest.fixture
def corrupt_checkpoint(tmp_path):
    path = tmp_path / "corrupt.pt"
    path.write_bytes(b"not a checkpoint at all")
    return path


@pytest.mark.parametrize("command, argv, words", [
    (["eval", "ate"], ["--checkpoint", "{missing}"], ["does not exist"]),
    (["eval", "ate"], ["--checkpoint", "{corrupt}"], ["cannot load checkpoint", "corrupt.pt"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--set", "observations.history_length=7", "--num-envs", "2",
                       "--terrain", "flat", *ONE_THREAD], ["expects observation groups", "history"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--scenario", "FR_kalf:locked"], ["unknown joint", "FR_calf"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--scenario", "FR_calf:frozen"], ["unknown fault kind", "weakened"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--json", "{tmp}/x.txt"], ["--json", ".json"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--terrain", "moon"], ["moon", "fractal"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--true-inputs", "speed"], ["'speed'", "lin_vel, fault"]),
    (["eval", "transition"], ["--checkpoint", "{corrupt}", "--out", "{tmp}/t.png"], ["cannot load checkpoint"]),
    (["eval", "ate"], ["--checkpoint", "{ckpt}", "--fault-onset", "10"], ["--fault-onset 10.0 s", "--seconds 10"]),
    (["eval", "transition"], ["--checkpoint", "{ckpt}", "--out", "{tmp}/t.png", "--fault", "none"],
     ["needs a joint fault"]),
    (["eval", "transition"], ["--checkpoint", "{ckpt}", "--out", "{tmp}/t.png", "--onset", "9"],
     ["--onset", "--seconds"]),
    (["play"], ["--checkpoint", "{ckpt}"], ["--rerun", "--viewer"]),
    (["play"], ["--checkpoint", "{missing}", "--rerun", "{tmp}/p.rrd"], ["does not exist"]),
    (["play"], ["--checkpoint", "{ckpt}", "--viewer"], ["needs a display"]),
    (["plot", "curves"], ["{tmp}", "--out", "{tmp}/c.png"], ["no tensorboard event files"]),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, tiny_checkpoint, corrupt_checkpoint, capsys, monkeypatch,
                                              command, argv, words):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    names = {"missing": tmp_path / "nowhere.pt", "corrupt": corrupt_checkpoint, "ckpt": tiny_checkpoint}
    filled = [a.format(tmp=tmp_path, **names) for a in argv]
    assert cli.main([*command, *filled]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("legged-fault: error: "), err
    for word in words:
        assert word in err, (word, err)
