"""The split between the simulator's host memory and the task's device: the task's tensors on
TaskCfg.device, the simulator's state in one packed copy per step, nothing per env. On a CPU the
`cpu` device stands for both sides; the tests marked for CUDA run where torch sees a GPU."""

import importlib.util

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

from legged_fault import cli
from legged_fault.envs import locomotion_env
from legged_fault.envs.disturbances import PushCfg
from legged_fault.envs.faults import FaultCfg
from legged_fault.envs.locomotion_env import FaultLocomotionEnv
from legged_fault.envs.observations import ObservationCfg
from legged_fault.envs.simulator import STATE_LAYOUT, STATE_WIDTH, make_simulator, unpack_state
from legged_fault.envs.terrain import TerrainCfg
from tests.conftest import small_cfg
from tests.task_helpers import random_actions, task_cfg

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
DEVICES = ["cpu", pytest.param("cuda", marks=CUDA)]


def _tensors(value):
    """Every tensor inside nested dicts, lists and tuples (a step's return, a TensorDict)."""
    if isinstance(value, torch.Tensor):
        yield value
    elif isinstance(value, dict) or hasattr(value, "items"):
        for item in value.values():
            yield from _tensors(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _tensors(item)


def test_packed_state_holds_every_field_and_flags_the_unstable_envs():
    sim = make_simulator(small_cfg(3))
    qpos, qvel = sim.standing_state(1)
    qvel[0, 6:] = 1e9  # an exploding joint
    sim.reset(torch.tensor([1]), qpos, qvel)
    unstable = sim.step(sim.joint_pos.float() + 0.2)
    state = unpack_state(sim.state())
    assert sim.state().shape == (3, STATE_WIDTH) and sim.state().dtype == torch.float32
    for name in STATE_LAYOUT:
        if name != "unstable":
            assert torch.equal(state[name], getattr(sim, name).float()), name
    assert unstable.tolist() == [False, True, False]
    assert state["unstable"].tolist() == [0.0, 1.0, 0.0]
    qvel[:] = 0.0
    sim.reset(torch.tensor([1]), qpos, qvel)  # a reset env is stable again
    assert unpack_state(sim.state())["unstable"].tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("device", DEVICES)
def test_every_tensor_the_task_hands_rsl_rl_is_on_the_task_device(device):
    # episodes of 0.1 s: resets, episode logs and terminal observations within the few steps
    env = FaultLocomotionEnv(task_cfg(6, device=device, episode_length=0.1, terrain=TerrainCfg(preset="curriculum")))
    handed, logs = list(_tensors(env.get_observations())), []
    with torch.inference_mode():
        for actions in random_actions(8, 6):
            obs, rewards, dones, extras = env.step(actions.to(device))
            handed += [*_tensors(obs), rewards, dones, extras["time_outs"], extras["terminal_obs"]]
            logs.append(extras.get("log", {}))
    assert len(handed) > 50 and all(t.device.type == device for t in handed), {t.device for t in handed}
    # the episode log: metrics of the finished episodes (rsl-rl's logger moves them), nothing per env
    assert any(logs) and all(t.numel() <= 12 for t in _tensors(logs))


class _RecordingSim:
    """A simulator seen through its contract: each method call is logged, and reading a state field
    directly fails (the task takes the state from the packed `state()`)."""

    FIELDS = frozenset([*STATE_LAYOUT, "imu_acc", "joint_pos", "joint_vel", "base_pos", "base_quat",
                        "base_lin_vel_world", "base_ang_vel"])

    def __init__(self, sim):
        self._sim, self.calls = sim, []

    def __getattr__(self, name):
        if name in self.FIELDS:
            raise AssertionError(f"the task read sim.{name} directly")
        value = getattr(self._sim, name)
        if not callable(value):
            return value

        def call(*args, **kwargs):
            self.calls.append(name)
            return value(*args, **kwargs)

        return call


def _sim_calls_per_step(num_envs: int, steps: int = 12) -> list[list[str]]:
    env = FaultLocomotionEnv(task_cfg(num_envs, episode_length=0.1, faults=FaultCfg(fault_probability=1.0)))
    env.sim = env.faults.sim = recorder = _RecordingSim(env.sim)
    per_step = []
    with torch.inference_mode():
        for _ in range(steps):
            recorder.calls = []
            _, _, dones, extras = env.step(torch.zeros(num_envs, 12))
            assert torch.equal(dones.bool(), extras["time_outs"])  # standing: episodes end together, by time
            per_step.append(recorder.calls)
    return per_step


def test_the_simulator_sees_whole_batches_no_call_per_env():
    few, many = _sim_calls_per_step(3), _sim_calls_per_step(24)
    assert few == many  # the same calls whatever the number of envs
    for calls in few:
        assert calls.count("step") == 1 and calls.count("set_push_force") == 1
        # the state crosses once a step, once more after the step's resets
        assert calls.count("state") == 1 + calls.count("reset")
    assert any("reset" in calls for calls in few) and any("set_target_bounds" in calls for calls in few)


def test_same_seed_same_task_rollout_with_one_and_two_simulator_threads():
    outs = []
    for threads in (1, 2):
        cfg = task_cfg(16, nominal=False, episode_length=0.3, terrain=TerrainCfg(preset="curriculum"),
                       pushes=PushCfg(interval=(0.1, 0.2)))
        cfg.sim.threads = threads
        env = FaultLocomotionEnv(cfg)
        with torch.inference_mode():
            outs.append([env.step(a) for a in random_actions(25, 16)])
    for (obs_1, rew_1, done_1, _), (obs_2, rew_2, done_2, _) in zip(*outs):
        assert (obs_1 == obs_2).all()  # every group, element by element
        assert torch.equal(rew_1, rew_2) and torch.equal(done_1, done_2)
    assert sum(int(done.sum()) for _, _, done, _ in outs[0]) >= 16  # every env was reset on the way


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal of a machine without a CUDA device")
@pytest.mark.parametrize("argv", [["train", "--experiment", "paper"], ["bench", "train"]])
def test_cuda_without_a_gpu_is_one_line_before_any_work(tmp_path, capsys, monkeypatch, argv):
    def fail(*args, **kwargs):
        raise AssertionError("a simulator was built before the device was checked")

    monkeypatch.setattr(locomotion_env, "make_simulator", fail)
    log_dir = tmp_path / "run"
    more = ["--log-dir", str(log_dir)] if argv[0] == "train" else []
    assert cli.main([*argv, "--device", "cuda", *more]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and "no CUDA device" in err, err
    assert not log_dir.exists()


class _Built(Exception):
    """Stops a command as soon as its simulator would be built."""


@pytest.mark.parametrize("argv", [
    ["train", "--log-dir", "{tmp}/run"],
    ["bench", "train"],
    ["eval", "ate", "--checkpoint", "{checkpoint}", "--num-envs", "1"],
    pytest.param(["eval", "transition", "--checkpoint", "{checkpoint}", "--out", "{tmp}/fig.png"],
                 marks=pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None,
                                          reason="eval transition draws its figure with matplotlib")),
])
def test_threads_reach_the_simulator(tmp_path, monkeypatch, request, argv):
    def built(sim_cfg, *args, **kwargs):
        raise _Built(sim_cfg.threads)

    checkpoint = str(request.getfixturevalue("tiny_checkpoint")) if "{checkpoint}" in argv else ""
    monkeypatch.setattr(locomotion_env, "make_simulator", built)
    argv = [a.format(tmp=tmp_path, checkpoint=checkpoint) for a in argv]
    with pytest.raises(_Built) as threads:
        cli.main([*argv, "--threads", "3"])
    assert threads.value.args == (3,)


# --- on a CUDA device ---

class _Crossings(TorchDispatchMode):
    """Counts the copies between devices that torch runs: (from, to, element count) each."""

    def __init__(self):
        super().__init__()
        self.copies = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        # under inference mode `.to` reaches the mode undecomposed, elsewhere as `_to_copy`
        if func.overloadpacket in (torch.ops.aten.to, torch.ops.aten._to_copy, torch.ops.aten.copy_):
            source = args[1] if func.overloadpacket is torch.ops.aten.copy_ else args[0]
            if isinstance(source, torch.Tensor) and source.device != out.device:
                self.copies.append((source.device.type, out.device.type, source.numel()))
        return out


def _copies_per_step(num_envs: int, steps: int = 5) -> list[list[tuple[str, str, int]]]:
    env = FaultLocomotionEnv(task_cfg(num_envs, device="cuda"))  # 20 s episodes, standing: no resets
    per_step = []
    with torch.inference_mode():
        for _ in range(steps):
            with _Crossings() as crossings:
                env.step(torch.zeros(num_envs, 12, device="cuda"))
            per_step.append(crossings.copies)
    return per_step


@CUDA
def test_on_cuda_the_state_and_the_targets_cross_once_a_step_and_nothing_per_env():
    few, many = _copies_per_step(4), _copies_per_step(32)
    assert [len(c) for c in few] == [len(c) for c in many]
    for copies in many:
        assert copies.count(("cpu", "cuda", 32 * STATE_WIDTH)) == 1  # the packed state
        assert copies.count(("cuda", "cpu", 32 * 15)) == 1  # the joint targets and the push forces


@CUDA
def test_on_cuda_the_packed_state_is_pinned_and_the_task_state_on_the_gpu():
    env = FaultLocomotionEnv(task_cfg(4, device="cuda"))
    assert env.sim.state().is_pinned()
    assert env.joint_pos.is_cuda and env.foot_force.is_cuda and env.scan_heights.is_cuda


@CUDA
def test_a_step_on_cuda_equals_the_step_on_cpu():
    """The same physics (the simulator runs on the host either way) and the same task math on
    either device, to float rounding."""
    envs = []
    for device in ("cpu", "cuda"):
        cfg = task_cfg(8, device=device, terrain=TerrainCfg(preset="curriculum"),
                       faults=FaultCfg(fault_probability=0.0), observations=ObservationCfg(noise=False))
        envs.append(FaultLocomotionEnv(cfg))
    qpos, qvel = envs[0].sim.qpos.clone(), envs[0].sim.qvel.clone()
    for env in envs:  # the generators differ between devices: the same spawn state and command for both
        env.sim.reset(torch.arange(8), qpos, qvel)
        env.commands.fix((0.6, 0.0, 0.3))
        env._refresh()
    for actions in random_actions(5, 8):
        (obs_cpu, rew_cpu, done_cpu, _), (obs_gpu, rew_gpu, done_gpu, _) = (env.step(actions.to(env.device))
                                                                            for env in envs)
        torch.testing.assert_close(envs[1].sim.qpos, envs[0].sim.qpos, rtol=0, atol=0)  # the same targets reached it
        for key in ("policy", "privileged", "base_lin_vel"):
            torch.testing.assert_close(obs_gpu[key].cpu(), obs_cpu[key], rtol=1e-4, atol=1e-4)
        torch.testing.assert_close(rew_gpu.cpu(), rew_cpu, rtol=1e-4, atol=1e-5)
        assert torch.equal(done_gpu.cpu(), done_cpu)


@CUDA
def test_training_iterations_on_cuda_write_a_checkpoint(tmp_path):
    from legged_fault.runners.runner import read_checkpoint
    from legged_fault.train import load_experiment, train

    cfg = load_experiment("cpu", {
        "device": "cuda", "task.sim.num_envs": 64, "task.sim.threads": 2, "task.terrain.preset": "flat",
        "max_iterations": 2, "algorithm.num_steps_per_env": 8, "log_dir": str(tmp_path / "run"),
    })
    final = train(cfg)[-1]
    ckpt = read_checkpoint(str(final))
    assert ckpt["iter"] == 1
    weights = list(_tensors(ckpt["actor_state_dict"]))
    assert weights and all(torch.isfinite(t).all() for t in weights)
