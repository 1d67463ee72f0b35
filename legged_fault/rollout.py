"""`legged-fault rollout`: run a policy in a forced fault scenario and save per-step arrays (.npz).

Every array is (T, N, ...) for T policy steps of N envs (`time` is (T,)). Row t holds the state
reached by step t, before any reset; `done[t]` says that env was reset after it (it fell or went
unstable; the episode is made as long as the rollout, so no time-out cuts it), and row t + 1 then
starts from a fresh spawn with the forced scenario kept. docs/evaluation.md lists the arrays.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, apply_overrides, check_out_path, check_positive
from legged_fault.envs.commands import parse_command
from legged_fault.envs.faults import FaultScenario, parse_scenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from legged_fault.envs.robot import RobotCfg
from legged_fault.envs.scene import load_robot_spec
from legged_fault.envs.terrain import TerrainCfg

SCRIPTED = ("zero", "random")
PROGRESS_EVERY = 5.0  # s of wall time between progress lines


class ScriptedPolicy:
    """Actions that ignore the observation: all zero (the default pose), or uniform in [-1, 1]."""

    def __init__(self, kind: str, num_envs: int, seed: int):
        self.kind, self.num_envs = kind, num_envs
        self._gen = torch.Generator().manual_seed(seed)

    def act(self, obs: TensorDict) -> torch.Tensor:
        if self.kind == "zero":
            return torch.zeros(self.num_envs, 12)
        return 2 * torch.rand(self.num_envs, 12, generator=self._gen) - 1


def joint_ranges(robot: RobotCfg) -> torch.Tensor:
    """(12, 2) joint ranges from the robot's MJCF alone: cheap, so bad faults fail before any simulation."""
    return torch.as_tensor(load_robot_spec(robot).compile().jnt_range[1:], dtype=torch.float32)


def check_out(out: str) -> Path:
    return check_out_path("--out", out, (".npz",))


def check_policy(policy: str) -> dict | None:
    """The checkpoint `policy` names, read and checked (None for a scripted policy)."""
    if policy in SCRIPTED:
        return None
    if not Path(policy).is_file():
        raise ConfigError(f"--policy {policy!r} is neither {' nor '.join(SCRIPTED)} nor a checkpoint file")
    try:  # the training side provides the loader; fail here, before simulating, if it is missing
        from legged_fault.runners.policy_io import read_policy_checkpoint
    except ImportError as exc:
        raise ConfigError(f"cannot load checkpoint {policy!r}: no checkpoint loader ({exc})") from None
    return read_policy_checkpoint(policy)


def make_policy(policy: str, env: FaultLocomotionEnv, seed: int, ckpt: dict | None = None):
    if policy in SCRIPTED:
        return ScriptedPolicy(policy, env.num_envs, seed)
    from legged_fault.runners.policy_io import load_policy

    return load_policy(policy, env, ckpt=ckpt)


def build_env(cfg: TaskCfg, scenarios: list[FaultScenario], command: tuple[float, float, float]) -> FaultLocomotionEnv:
    """The task in one block of cfg.sim.num_envs envs per scenario, block b forced into scenarios[b],
    held at one command; every block starts alike (FaultLocomotionEnv.replicate), so the scenarios
    are compared on the same spawn spots and physics, and the same seed gives the same rollout."""
    n = cfg.sim.num_envs
    cfg = copy.deepcopy(cfg)
    cfg.sim.num_envs = n * len(scenarios)
    env = FaultLocomotionEnv(cfg)
    for b, scenario in enumerate(scenarios):
        env.force_faults(scenario, torch.arange(b * n, (b + 1) * n))
    env.commands.fix(command)
    env.replicate(n)
    return env


def split_blocks(arrays: dict[str, np.ndarray], blocks: int) -> list[dict[str, np.ndarray]]:
    """run()'s arrays of a build_env env, one dict per block (`time` is shared)."""
    n = arrays["done"].shape[1] // blocks
    return [{k: v if v.ndim == 1 else v[:, b * n : (b + 1) * n] for k, v in arrays.items()} for b in range(blocks)]


def record(env: FaultLocomotionEnv, obs: TensorDict) -> dict[str, torch.Tensor]:
    """The per-env arrays of one step, before any reset."""
    sim = env.sim
    return {
        "base_pos": env.base_pos, "base_quat": env.base_quat, "base_lin_vel": obs["base_lin_vel"],
        "base_ang_vel": env.base_ang_vel, "joint_pos": env.joint_pos, "joint_vel": env.joint_vel,
        "joint_target": sim.joint_targets, "joint_torque": sim.joint_torque, "foot_contact_force": sim.foot_force,
        "command": env.commands.command, "fault": obs["fault"],
    }


def run(env: FaultLocomotionEnv, policy, steps: int) -> dict[str, np.ndarray]:
    estimates = getattr(policy, "estimates", None)
    arrays: dict[str, np.ndarray] = {}
    done = np.zeros((steps, env.num_envs), dtype=bool)
    obs = env.get_observations()
    started = last_report = time.perf_counter()
    for t in range(steps):
        obs, _, dones, _ = env.step(policy.act(obs))
        row = record(env, obs)
        if estimates is not None:
            row |= {f"{name}_estimate": value for name, value in estimates(obs).items()}
        for name, value in row.items():
            if name not in arrays:
                arrays[name] = np.empty((steps, *value.shape), dtype=np.float32)
            arrays[name][t] = value.detach().cpu().numpy()
        done[t] = dones.bool().cpu().numpy()
        if done[t].any():
            env.reset_envs(torch.from_numpy(np.flatnonzero(done[t])).to(env.device))
            obs = env.get_observations()
        if time.perf_counter() - last_report > PROGRESS_EVERY:
            last_report = time.perf_counter()
            rate = (t + 1) / (last_report - started)
            print(f"rollout: step {t + 1}/{steps} ({rate:.0f} steps/s)", file=sys.stderr, flush=True)
    arrays["time"] = (np.arange(1, steps + 1) * env.dt).astype(np.float64)
    arrays["done"] = done
    return arrays


def rollout_task(seed: int, terrain: str, seconds: float, num_envs: int) -> TaskCfg:
    """The training task for a run of `seconds`: episodes outlast it, so only falls end one, and
    done envs wait for run() to reset them after their row is recorded."""
    cfg = TaskCfg(seed=seed, terrain=TerrainCfg(preset=terrain), episode_length=seconds + 1.0, auto_reset=False)
    cfg.sim.num_envs = num_envs
    return cfg


def rollout(policy: str, faults: list[str], onset: float, command: str, seconds: float, num_envs: int,
            terrain: str, seed: int, out: str, overrides: list[str] | None = None) -> dict[str, np.ndarray]:
    """Check every input, run the rollout, and write the arrays to `out` atomically."""
    path = check_out(out)
    check_positive("--seconds", seconds)
    check_positive("--num-envs", num_envs)
    ckpt = check_policy(policy)
    velocity = parse_command(command)
    cfg = rollout_task(seed, terrain, seconds, num_envs)
    if ckpt is not None:
        from legged_fault.runners.policy_io import history_frames

        cfg.observations.history_length = history_frames(ckpt)
    apply_overrides(cfg, overrides or [])
    scenario = parse_scenario(faults or ["none"], onset, joint_ranges(cfg.sim.robot))
    env = build_env(cfg, [scenario], velocity)
    steps = max(1, int(round(seconds / env.dt)))
    arrays = run(env, make_policy(policy, env, seed, ckpt), steps)
    write_atomic(path, lambda f: np.savez(f, **arrays))
    print(f"rollout: {steps} steps x {num_envs} envs, {int(arrays['done'].sum())} resets -> {path}")
    return arrays
