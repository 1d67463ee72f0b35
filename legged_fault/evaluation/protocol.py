"""What the evaluation commands share: the evaluation task, built with the observation history the
checkpoint reads, and one forced scenario rolled out with the checkpoint's policy (legged_fault.rollout's
env and loop). The commands check all their input, the checkpoint included, before they simulate."""

from __future__ import annotations

import math

import numpy as np

from legged_fault.config import apply_overrides, check_positive
from legged_fault.envs.faults import FaultScenario, parse_scenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from legged_fault.modules.femnet import OBS_DIM
from legged_fault.rollout import build_env, joint_ranges, rollout_task, run
from legged_fault.runners.policy_io import load_policy


def history_frames(ckpt: dict) -> int:
    """How many observations the checkpoint's policy reads (its `history` group)."""
    return max(1, ckpt["obs_layout"].get("history", OBS_DIM) // OBS_DIM)


def eval_task(ckpt: dict, num_envs: int, terrain: str, seconds: float, seed: int,
              overrides: list[str] | None = None) -> TaskCfg:
    """The training task under evaluation settings: no pushes (the protocols measure tracking under
    faults), observation noise kept, episodes longer than the run so only falls end one."""
    check_positive("--num-envs", num_envs)
    check_positive("--seconds", seconds)
    cfg = rollout_task(seed, terrain, seconds, num_envs)
    cfg.pushes.enabled = False
    cfg.observations.history_length = history_frames(ckpt)
    return apply_overrides(cfg, overrides or [])


def scenario(specs: list[str], onset: float, cfg: TaskCfg) -> FaultScenario:
    return parse_scenario(specs, onset, joint_ranges(cfg.sim.robot))


def rollout_checkpoint(path: str, ckpt: dict, cfg: TaskCfg, faults: FaultScenario,
                       command: tuple[float, float, float], seconds: float, true_inputs: tuple[str, ...] = ()
                       ) -> tuple[FaultLocomotionEnv, dict[str, np.ndarray]]:
    """A fresh env per call, built from the same config and seed: every scenario starts from the
    same spawn spots and physical variation. Returns the env and legged_fault.rollout's arrays."""
    env = build_env(cfg, faults, command)
    policy = load_policy(path, env, ckpt=ckpt, true_inputs=true_inputs)
    return env, run(env, policy, max(1, int(round(seconds / env.dt))))


def finite_or_none(value: float | None) -> float | None:
    """JSON has no nan: an undefined value is null."""
    return None if value is None or not math.isfinite(value) else float(value)
