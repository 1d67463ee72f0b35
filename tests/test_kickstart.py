"""Kickstarting: a teacher's actions as a second target on the samples of the faults it teaches."""

from __future__ import annotations

import copy
import re

import pytest
import torch

from legged_fault import cli
from legged_fault.runners.kickstart import Kickstart, KickstartCfg
from legged_fault.runners.mirror import mirrored_obs
from legged_fault.train import train
from tests.task_helpers import force
from tests.test_training import make_runner, rollout, small_cfg


def _kickstarted(tmp_path, teacher, joints: str = "FL_calf", mirror: bool = True, anneal_iterations: int = 0):
    return make_runner(small_cfg(tmp_path, **{"algorithm.kickstart.teacher": str(teacher),
                                              "algorithm.kickstart.joints": joints,
                                              "algorithm.kickstart.mirror": mirror,
                                              "algorithm.kickstart.anneal_iterations": anneal_iterations}))


def _stored_batch(runner, specs: list[str]):
    force(runner.env, specs)
    rollout(runner)
    batch = runner.alg.storage.observations.flatten(0, 1).clone()
    runner.alg.storage.clear()
    return batch


def test_kickstart_pulls_the_policy_towards_the_teacher_on_the_taught_fault_only(tmp_path, tiny_run):
    runner = _kickstarted(tmp_path, tiny_run("dreamflex"), mirror=False)
    alg = runner.alg
    taught = _stored_batch(runner, ["FL_calf:locked"])
    losses = [alg._kickstart_step(taught) for _ in range(60)]
    assert all(n == len(taught) for _, n in losses)  # every sample has the FL calf locked
    assert losses[-1][0] < 0.2 * losses[0][0], (losses[0], losses[-1])
    other = _stored_batch(runner, ["RR_calf:locked"])
    head = [p.clone() for p in alg.actor.mlp.parameters()]
    assert alg._kickstart_step(other) == (0.0, 0)
    assert all(torch.equal(a, b) for a, b in zip(head, alg.actor.mlp.parameters()))


def test_the_weight_scales_the_step_and_annealing_rests_the_teacher(tmp_path, tiny_run):
    runner = _kickstarted(tmp_path, tiny_run("dreamflex"), anneal_iterations=4)
    alg = runner.alg
    assert [alg.kickstart.weight(i) for i in (0, 2, 4, 9)] == [1.0, 0.5, 0.0, 0.0]
    taught = _stored_batch(runner, ["FL_calf:locked"])
    head = [p.detach().clone() for p in alg.actor.mlp.parameters()]
    fresh = copy.deepcopy(alg.kickstart_optimizer.state_dict())

    def step_size(weight: float) -> float:
        with torch.no_grad():
            for p, p0 in zip(alg.actor.mlp.parameters(), head):
                p.copy_(p0)
        alg.kickstart_optimizer.load_state_dict(copy.deepcopy(fresh))
        alg._kickstart_step(taught, weight)
        return sum((p - p0).norm() ** 2 for p, p0 in zip(alg.actor.mlp.parameters(), head)).sqrt().item()

    # Adam's first step is lr x sign-like: a scaled loss would leave it as it is, a scaled rate halves it
    assert step_size(0.5) == pytest.approx(0.5 * step_size(1.0), rel=1e-3)
    force(runner.env, ["FL_calf:locked"])
    rollout(runner)
    alg.iteration = 4  # annealed out: the teacher is not asked
    alg.kickstart.teacher.act = lambda obs: pytest.fail("the annealed-out teacher was asked")
    losses = alg.update()
    assert losses["kickstart_weight"] == 0.0 and losses["kickstart_share"] == 0.0 and losses["kickstart"] == 0.0


def test_the_mirrored_fault_is_taught_the_mirror_of_the_teachers_action(tmp_path, tiny_run):
    runner = _kickstarted(tmp_path, tiny_run("dreamflex"))
    kick, env = runner.alg.kickstart, runner.env
    left = _stored_batch(runner, ["FL_calf:locked"])
    right = mirrored_obs(env.mirror, left)
    assert (right["fault"][:, 5] == 1).all()  # FR calf
    mask, target = kick.targets(right)
    assert mask.all()
    torch.testing.assert_close(target, env.mirror.actions(kick.teacher.act(left)))
    unmirrored = Kickstart(KickstartCfg(teacher="t", joints="FL_calf", mirror=False), kick.teacher, env.mirror, "cpu")
    assert not unmirrored.targets(right)[0].any()


def test_a_kickstarted_run_logs_its_loss_saves_its_optimizer_and_resumes(tmp_path, tiny_run):
    extra = {"algorithm.kickstart.teacher": str(tiny_run("dreamflex")), "algorithm.kickstart.joints": "FL_calf,RL_hip"}
    runner = make_runner(small_cfg(tmp_path, **extra))
    rollout(runner)
    losses = runner.alg.update()
    assert "kickstart" in losses and 0 <= losses["kickstart_share"] <= 1
    train(small_cfg(tmp_path, **extra))
    ckpt = torch.load(tmp_path / "dreamflex" / "model_1.pt", weights_only=False)
    assert "kickstart_optimizer_state_dict" in ckpt
    train(small_cfg(tmp_path, max_iterations=3, **extra), resume=True)
    assert (tmp_path / "dreamflex" / "model_2.pt").is_file()


def test_kickstart_rejects_bad_input_in_one_line(tmp_path, tiny_run, capsys):
    teacher = str(tiny_run("dreamflex"))
    cases = [
        (["--set", f"algorithm.kickstart.teacher={teacher}", "--set", "algorithm.kickstart.joints=FL_calv"],
         "unknown joint 'FL_calv'.*FR_calf"),
        (["--set", f"algorithm.kickstart.teacher={teacher}"], "needs algorithm.kickstart.joints"),
        (["--set", f"algorithm.kickstart.teacher={tmp_path}/none.pt", "--set", "algorithm.kickstart.joints=FL_calf"],
         "does not exist"),
        (["--variant", "oracle", "--set", f"algorithm.kickstart.teacher={teacher}",
          "--set", "algorithm.kickstart.joints=FL_calf"], "variants with an estimator"),
        (["--set", f"algorithm.kickstart.teacher={teacher}", "--set", "algorithm.kickstart.joints=FL_calf",
          "--set", "task.observations.history_length=7"], "teacher .* expects observation groups"),
        (["--set", f"algorithm.kickstart.teacher={teacher}", "--set", "algorithm.kickstart.joints=FL_calf",
          "--set", "algorithm.kickstart.anneal_iterations=-5"], "anneal_iterations must be >= 0"),
        (["--set", "algorithm.kickstart.weight=0"], r"algorithm\.kickstart\.weight must be > 0, got 0"),
    ]
    for i, (argv, pattern) in enumerate(cases):
        assert cli.main(["train", "--log-dir", str(tmp_path / f"run{i}"), "--num-envs", "16", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and re.search(pattern, err), err
        assert not (tmp_path / f"run{i}").exists()  # refused before the run folder is made
