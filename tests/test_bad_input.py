"""Bad input: one clear error line naming the problem and the allowed values, before any work."""

import pytest

from legged_fault import benchmarks, cli


@pytest.fixture(autouse=True)
def no_simulation(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("a simulator was built before the input was checked")

    monkeypatch.setattr(benchmarks, "make_simulator", fail)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--num-envs", "0"], ["num_envs", "positive"]),
        (["--set", "randomization.foot_fricton=0.5,1.0"], ["unknown config key", "foot_friction"]),
        (["--set", "nosuchgroup.x=1"], ["unknown config key", "num_envs", "randomization"]),
        (["--set", "robot.model_path=/nonexistent/go1.xml"], ["cannot read model file", "/nonexistent/go1.xml"]),
        (["--set", "randomization.kp_factor=1.2,0.9"], ["kp_factor", "min 1.2 > max 0.9"]),
        (["--set", "contact.cone=round"], ["contact.cone", "pyramidal", "elliptic"]),
        (["--set", "decimation=four"], ["decimation", "expected an integer", "four"]),
        (["--set", "threads"], ["KEY=VALUE"]),
    ],
)
def test_bench_sim_rejects_bad_input_in_one_line(capsys, argv, words):
    assert cli.main(["bench", "sim", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("legged-fault: error: ")
    for word in words:
        assert word in err, (word, err)


def test_corrupt_model_file_is_one_clear_error(tmp_path):
    from legged_fault.config import ConfigError
    from legged_fault.envs.robot import RobotCfg
    from legged_fault.envs.simulator import SimCfg, make_simulator

    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ConfigError, match=r"cannot load robot model .*broken.xml") as info:
        make_simulator(SimCfg(num_envs=1, robot=RobotCfg(model_path=str(bad))))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("command", [["train"], ["bench", "train"], ["eval", "ate", "--checkpoint", "x.pt"]])
def test_a_set_without_equals_sign_is_one_line_before_any_work(capsys, command):
    assert cli.main([*command, "--set", "task.sim.threads"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "'task.sim.threads' must be KEY=VALUE" in err
