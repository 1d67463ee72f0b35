"""Staged experiments: runs trained first in the run's own subfolders, e.g. a kickstart teacher."""

from __future__ import annotations

import re

import pytest
import torch
import yaml

from legged_fault import cli
from legged_fault.config import to_plain
from legged_fault.train import checkpoints, iterations_left, load_experiment, resume_cfg, stage_cfgs
from tests.test_training import SMALL

ONE_HOT_FL_CALF = [0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
FOUR_CALVES = [0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1]


def write_experiment(tmp_path, **changes) -> str:
    """A tiny copy of experiments/cpu_kickstart.yaml: a teacher of 2 iterations on the FL calf,
    trained on to 3 with every calf, then the run itself, kickstarted by the teacher's last checkpoint."""
    data = {"extends": "cpu", **SMALL,
            "stages": [{"folder": "teach", "max_iterations": 2,
                        "set": {"task.faults.joint_weights": ONE_HOT_FL_CALF, "task.faults.locked_probability": 1.0}},
                       {"folder": "teach", "max_iterations": 3, "set": {"task.faults.joint_weights": FOUR_CALVES}}],
            "algorithm.kickstart.teacher": "{log_dir}/teach/model_2.pt", "algorithm.kickstart.joints": "FL_calf"}
    data.update(changes)
    path = tmp_path / "staged.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def names(folder) -> list[str]:
    return [p.name for p in checkpoints(folder)]


def test_a_staged_run_trains_its_stages_then_learns_from_the_last_and_resumes_where_it_was_killed(tmp_path, capsys):
    run, teach = tmp_path / "run", tmp_path / "run" / "teach"
    assert cli.main(["train", "--experiment", write_experiment(tmp_path), "--log-dir", str(run)]) == 0
    assert names(teach) == ["model_0.pt", "model_1.pt", "model_2.pt"]
    assert names(run) == ["model_0.pt", "model_1.pt"]
    # the second stage went on from the first's settings, its own on top, as a resume with --set does
    first, second = load_experiment(str(teach / "config_until_1.yaml")), load_experiment(str(teach / "config.yaml"))
    assert list(first.task.faults.joint_weights) == ONE_HOT_FL_CALF
    assert list(second.task.faults.joint_weights) == FOUR_CALVES and second.task.faults.locked_probability == 1.0
    assert first.algorithm.kickstart.teacher == "" and not first.stages  # a stage is taught by no one
    assert torch.load(teach / "model_2.pt", weights_only=False)["iter"] == 2
    # the run itself: the experiment's draw, kickstarted by the teacher's last checkpoint
    own = load_experiment(str(run / "config.yaml"))
    assert own.algorithm.kickstart.teacher == str(teach / "model_2.pt")
    assert own.task.faults.joint_weights != second.task.faults.joint_weights
    assert "kickstart_optimizer_state_dict" in torch.load(run / "model_1.pt", weights_only=False)
    out = capsys.readouterr().out
    assert f"{run}: 5 iterations to train, 2 stages first" in out  # 3 of the teacher's, 2 of the run's
    assert "stage 1/2: " in out and "stage 2/2: " in out

    # killed in the second stage: a resume trains on from there, then the run itself
    (teach / "model_2.pt").unlink()
    for ckpt in checkpoints(run):
        ckpt.unlink()
    done = (teach / "model_1.pt").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(["train", "--log-dir", str(run), "--resume"]) == 0
    assert f"{run}: 3 iterations to train" in capsys.readouterr().out
    assert names(teach) == ["model_0.pt", "model_1.pt", "model_2.pt"] and names(run) == ["model_0.pt", "model_1.pt"]
    assert (teach / "model_1.pt").stat().st_mtime_ns == done
    # killed in the run itself: the stages are done and not trained again
    (run / "model_1.pt").unlink()
    done = (teach / "model_2.pt").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(["train", "--log-dir", str(run), "--resume"]) == 0
    assert names(run) == ["model_0.pt", "model_1.pt"] and (teach / "model_2.pt").stat().st_mtime_ns == done
    assert "stage 1/2" not in capsys.readouterr().out
    # a fresh run refuses the folder, its stages' checkpoints included
    (run / "model_0.pt").unlink(), (run / "model_1.pt").unlink()
    assert cli.main(["train", "--experiment", write_experiment(tmp_path), "--log-dir", str(run)]) == 2
    assert "teach already holds checkpoints: pass --resume" in capsys.readouterr().err


@pytest.mark.parametrize("changes, pattern", [
    ({"stages": [{"folder": "teach", "max_iterations": 2, "iterations": 3}]},
     r"stages\[0\]: unknown key 'iterations'; allowed: folder, max_iterations, set"),
    ({"stages": [{"folder": "a/b", "max_iterations": 2}]}, "folder 'a/b' must be a plain folder name"),
    ({"stages": [{"folder": "teach", "max_iterations": 0}]}, "teach: max_iterations must be an integer >= 1"),
    ({"stages": [{"folder": "teach", "max_iterations": 2}, {"folder": "teach", "max_iterations": 2}]},
     "teach goes on to 2 iterations, not past the 2 of its earlier stage"),
    ({"stages": [{"folder": "teach", "max_iterations": 2, "set": {"task.faults.lock_probability": 1.0}}]},
     "stages: teach: unknown config key 'task.faults.lock_probability'"),
    ({"algorithm.kickstart.teacher": "{log_dir}/teach/model_5.pt"},
     r"teacher '.*/teach/model_5.pt' is neither a file nor the last checkpoint of a stage "
     r"\(.*/teach/model_1.pt, .*/teach/model_2.pt\)"),
    ({"extends": "staged.yaml"}, "extends itself"),
    ({"stages": [{"folder": "teach", "max_iterations": 2, "set": {"max_iterations": 5}}]},
     "stages: teach: max_iterations is the stage's own"),
    ({"stages": [{"folder": "teach", "max_iterations": 2, "set": {"task.seed": 9}}]},
     "stages: teach: task.seed is 9 but a training run sets it from seed"),
])
def test_bad_stages_fail_in_one_line_before_any_training(tmp_path, capsys, changes, pattern):
    path = write_experiment(tmp_path, **changes)
    assert cli.main(["train", "--experiment", path, "--log-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(pattern, err), err
    assert not (tmp_path / "run").exists()


def test_cpu_kickstart_is_the_recipe_of_three_commands(tmp_path):
    """experiments/cpu_kickstart.yaml trains what the three commands of docs/lab_notebook/training_on_a_cpu.md
    do: the teacher, its folder resumed with every calf, then the kickstarted run."""
    cfg = load_experiment("cpu_kickstart", {"log_dir": "runs/x"})
    first, second = stage_cfgs(cfg)
    teacher = "task.faults.joint_weights"
    # every command from the box and the 512-256-128 critic, as the recipe was measured
    measured = {"task.commands.forward_share": 0.0, "algorithm.model.critic_hidden_dims": (512, 256, 128)}
    assert to_plain(first) == to_plain(load_experiment("cpu", measured | {
        "max_iterations": 450, "log_dir": "runs/x/calf_teacher", teacher: ONE_HOT_FL_CALF,
        "task.faults.locked_probability": 1.0}))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(to_plain(first), sort_keys=False))
    resumed = resume_cfg(str(tmp_path), {teacher: ",".join(map(str, FOUR_CALVES)), "max_iterations": 650})
    resumed.log_dir = second.log_dir
    assert to_plain(second) == to_plain(resumed)
    cfg.algorithm.kickstart.teacher = cfg.algorithm.kickstart.teacher.replace("{log_dir}", "runs/x")
    cfg.stages = []
    assert to_plain(cfg) == to_plain(load_experiment("cpu", measured | {
        "max_iterations": 350, "log_dir": "runs/x", "algorithm.kickstart.teacher": "runs/x/calf_teacher/model_649.pt",
        "algorithm.kickstart.joints": "FL_calf,RL_calf"}))


@pytest.mark.parametrize("experiment, saved, left", [
    ("cpu_kickstart", [], 650 + 350),
    ("cpu_kickstart", ["calf_teacher/model_300.pt"], 349 + 350),  # killed in the first stage
    ("cpu_kickstart", ["calf_teacher/model_449.pt"], 200 + 350),  # between the stages
    ("cpu_kickstart", ["calf_teacher/model_649.pt", "model_200.pt"], 149),
    ("cpu_kickstart", ["calf_teacher/model_649.pt", "model_349.pt"], 0),
    ("cpu", ["model_349.pt"], 1700 - 350),  # experiments/cpu.yaml trains 1700
])
def test_iterations_left_count_every_stage_and_phase(tmp_path, experiment, saved, left):
    cfg = load_experiment(experiment, {"log_dir": str(tmp_path)})
    for name in saved:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).touch()
    assert iterations_left(cfg) == left


def test_iterations_left_count_both_phases_of_kim(tmp_path):
    cfg = load_experiment("cpu", {"variant": "kim", "max_iterations": 100, "log_dir": str(tmp_path)})
    assert iterations_left(cfg) == 200
    (tmp_path / "teacher").mkdir()
    (tmp_path / "teacher" / "model_49.pt").touch()
    assert iterations_left(cfg) == 50 + 100
    (tmp_path / "model_9.pt").touch()  # the student has begun: the teacher is done
    assert iterations_left(cfg) == 90
