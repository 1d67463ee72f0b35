"""`legged-fault rollout`: the npz it writes, the forced scenario in it, and bad input."""

import sys

import numpy as np
import pytest

from legged_fault import cli, rollout
from legged_fault.envs.robot import JOINT_NAMES
from tests.task_helpers import turn_over

FR_CALF = JOINT_NAMES.index("FR_calf")
PER_ENV = {  # trailing shape of each (T, N, ...) array
    "base_pos": (3,), "base_quat": (4,), "base_lin_vel": (3,), "base_ang_vel": (3,), "joint_pos": (12,),
    "joint_vel": (12,), "joint_target": (12,), "joint_torque": (12,), "foot_contact_force": (4,),
    "command": (3,), "fault": (12,), "done": (),
}


def run_cli(tmp_path, *argv: str, out: str = "run.npz") -> dict[str, np.ndarray]:
    path = tmp_path / out
    assert cli.main(["rollout", "--out", str(path), "--set", "sim.threads=1", *argv]) == 0
    with np.load(path) as data:
        return dict(data)


def test_zero_policy_writes_every_array_shaped_t_n(tmp_path):
    data = run_cli(tmp_path, "--policy", "zero", "--seconds", "0.2", "--num-envs", "3", "--command", "0.5,0,0.2")
    assert set(data) == set(PER_ENV) | {"time"}
    assert data["time"].shape == (10,)
    np.testing.assert_allclose(data["time"], 0.02 * np.arange(1, 11))
    for name, shape in PER_ENV.items():
        assert data[name].shape == (10, 3, *shape), name
    np.testing.assert_allclose(data["command"], np.broadcast_to([0.5, 0.0, 0.2], (10, 3, 3)), rtol=1e-6)
    assert not data["fault"].any() and not data["done"].any()  # `--fault` defaults to none
    assert data["done"].dtype == np.bool_
    np.testing.assert_allclose(np.linalg.norm(data["base_quat"], axis=-1), 1.0, atol=1e-5)
    # the robots stand on the default pose: the feet carry the weight
    assert (data["foot_contact_force"][-1].sum(-1) > 50).all()
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was renamed


def test_locked_joint_target_stays_within_the_lock_under_random_actions(tmp_path):
    data = run_cli(tmp_path, "--policy", "random", "--fault", "FR_calf:locked:-1.2", "--seconds", "0.5",
                   "--num-envs", "2", "--seed", "4")
    target = data["joint_target"][..., FR_CALF]
    assert (np.abs(target - (-1.2)) <= 0.05 + 1e-6).all()
    others = np.delete(data["joint_target"], FR_CALF, axis=-1) - np.delete(data["joint_pos"], FR_CALF, axis=-1)
    assert np.abs(others).max() > 0.1  # the random actions do move the healthy joints' targets
    expected = np.zeros(12)
    expected[FR_CALF] = 1.0
    np.testing.assert_array_equal(data["fault"], np.broadcast_to(expected, data["fault"].shape))


def test_weakened_joint_torque_and_the_onset(tmp_path):
    data = run_cli(tmp_path, "--policy", "random", "--fault", "RR_thigh:weakened:0.0", "--fault-onset", "0.2",
                   "--seconds", "0.4", "--num-envs", "2")
    rr_thigh = JOINT_NAMES.index("RR_thigh")
    before, after = data["time"] <= 0.2 - 1e-6, data["time"] > 0.2 + 0.02 + 1e-6
    assert not data["fault"][before].any() and (data["fault"][after][..., rr_thigh] == 1).all()
    assert (np.abs(data["joint_torque"][before][..., rr_thigh]) > 0).any()
    assert (data["joint_torque"][after][..., rr_thigh] == 0).all()  # k_tau = 0


def test_random_rollouts_repeat_with_the_seed(tmp_path):
    argv = ["--policy", "random", "--seconds", "0.1", "--num-envs", "2", "--terrain", "flat"]
    a = run_cli(tmp_path, *argv, "--seed", "1", out="a.npz")
    b = run_cli(tmp_path, *argv, "--seed", "1", out="b.npz")
    c = run_cli(tmp_path, *argv, "--seed", "2", out="c.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["joint_target"], c["joint_target"])


def test_fallen_envs_are_reset_with_the_scenario_kept(tmp_path, monkeypatch):
    # a robot that starts upside down falls at once; its next row is a fresh upright spawn
    build = rollout.build_env

    def upside_down(*args):
        env = build(*args)
        turn_over(env, 0)
        return env

    monkeypatch.setattr(rollout, "build_env", upside_down)
    data = run_cli(tmp_path, "--policy", "zero", "--fault", "FR_calf:locked", "--seconds", "0.1", "--num-envs", "2")
    assert data["done"][0].tolist() == [True, False] and data["done"][1:].sum() == 0
    assert data["base_pos"][1, 0, 2] > 0.25 and data["fault"][:, :, FR_CALF].all()


class _Estimating:
    def __init__(self, num_envs: int):
        self.num_envs = num_envs

    def act(self, obs):
        return obs["policy"][:, :12] * 0

    def estimates(self, obs):
        return {"fault": obs["fault"] * 0.5, "lin_vel": obs["base_lin_vel"] + 1.0}


def test_checkpoint_policy_with_estimates(tmp_path, monkeypatch):
    ckpt = tmp_path / "model.pt"
    ckpt.write_bytes(b"")
    monkeypatch.setattr(rollout, "check_policy", lambda policy: None)  # no checkpoint to read: a stand-in policy
    monkeypatch.setattr(rollout, "make_policy", lambda policy, env, seed, ckpt: _Estimating(env.num_envs))
    data = run_cli(tmp_path, "--policy", str(ckpt), "--fault", "FR_calf:weakened:0.1", "--seconds", "0.1")
    assert data["fault_estimate"].shape == (5, 1, 12) and data["lin_vel_estimate"].shape == (5, 1, 3)
    np.testing.assert_allclose(data["fault_estimate"], 0.5 * data["fault"])
    np.testing.assert_allclose(data["lin_vel_estimate"], data["base_lin_vel"] + 1.0, rtol=1e-6)


@pytest.fixture
def no_simulation(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("the simulation started before the input was checked")

    monkeypatch.setattr(rollout, "FaultLocomotionEnv", fail)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--fault", "FR_kalf:locked"], ["unknown joint", "FR_calf", "RL_hip"]),
        (["--fault", "FR_calf:frozen"], ["unknown fault kind", "locked, weakened"]),
        (["--fault", "FR_calf:locked:0.3"], ["q_cen 0.3", "joint range [-2.818, -0.888]"]),
        (["--fault", "RR_thigh:weakened:1.2"], ["k_tau 1.2", "[0, 1]"]),
        (["--fault", "FR_calf:locked", "--fault-onset", "-1"], ["onset", ">= 0"]),
        (["--command", "1,0"], ["vx,vy,yaw"]),
        (["--seconds", "0"], ["--seconds", "> 0"]),
        (["--num-envs", "0"], ["--num-envs", "> 0"]),
        (["--policy", "greedy"], ["greedy", "zero", "random", "checkpoint"]),
        (["--terrain", "moon"], ["moon", "flat", "curriculum"]),
        (["--set", "faults.max_faulty_joint=2"], ["unknown config key", "max_faulty_joints"]),
        (["--set", "faults.pacing=per_kind"], ["faults.pacing=per_kind", "no longer has", "joint"]),
    ],
)
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, no_simulation, argv, words):
    args = {"--policy": "zero"} | dict(zip(argv[::2], argv[1::2]))
    flat = [x for pair in args.items() for x in pair]
    assert cli.main(["rollout", "--out", str(tmp_path / "x.npz"), *flat]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("legged-fault: error: ")
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "x.npz").exists()


def test_bad_out_is_one_line_and_exit_code_2(tmp_path, capsys, no_simulation):
    for out, words in ((tmp_path / "x.csv", [".npz"]), (tmp_path / "nowhere" / "x.npz", ["does not exist"])):
        assert cli.main(["rollout", "--policy", "zero", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_checkpoint_without_a_loader_is_a_clear_error(tmp_path, capsys, no_simulation, monkeypatch):
    ckpt = tmp_path / "model.pt"
    ckpt.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "legged_fault.runners.policy_io", None)  # import fails
    assert cli.main(["rollout", "--policy", str(ckpt), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot load checkpoint" in err and str(ckpt) in err
