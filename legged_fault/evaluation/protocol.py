"""What the evaluation commands share: the evaluation task, built with the observation history the
checkpoint reads, and forced scenarios rolled out side by side with the checkpoint's policy (legged_fault.rollout's
env and loop). The commands check all their input, the checkpoint included, before they simulate."""

from __future__ import annotations

import math

import numpy as np

from legged_fault.config import apply_overrides, check_positive
from legged_fault.envs.faults import FaultScenario, parse_scenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from legged_fault.rollout import build_env, joint_ranges, rollout_task, run, split_blocks
from legged_fault.runners.policy_io import load_policy


def eval_task(frames: int, num_envs: int, terrain: str, seconds: float, seed: int,
              overrides: list[str] | None = None) -> TaskCfg:
    """The training task under evaluation settings, for a policy that reads `frames` observations
    (policy_io.history_frames): no pushes (the protocols measure tracking under faults), observation
    noise kept, episodes longer than the run so only falls end one. A robot is down when its trunk
    touches or it tilts past terminations.max_tilt: a knee on the ground is no fall (the ATE already
    charges a robot that crawls)."""
    check_positive("--num-envs", num_envs)
    check_positive("--seconds", seconds)
    cfg = rollout_task(seed, terrain, seconds, num_envs)
    cfg.pushes.enabled = False
    cfg.terminations.knee_contact = False
    cfg.observations.history_length = frames
    return apply_overrides(cfg, overrides or [])


def scenario(specs: list[str], onset: float, cfg: TaskCfg) -> FaultScenario:
    return parse_scenario(specs, onset, joint_ranges(cfg.sim.robot))


def rollout_checkpoint(path: str, ckpt: dict, cfg: TaskCfg, scenarios: list[FaultScenario],
                       command: tuple[float, float, float], seconds: float, true_inputs: tuple[str, ...] = ()
                       ) -> tuple[FaultLocomotionEnv, list[dict[str, np.ndarray]]]:
    """Every scenario at once, in one env of a block of cfg.sim.num_envs robots each (legged_fault.rollout's
    build_env: every block starts from the same spawn spots and physical variation). Returns the env and
    each scenario's arrays (legged_fault.rollout's run)."""
    env = build_env(cfg, scenarios, command)
    policy = load_policy(path, env, ckpt=ckpt, true_inputs=true_inputs)
    return env, split_blocks(run(env, policy, max(1, int(round(seconds / env.dt)))), len(scenarios))


def finite_or_none(value: float | None) -> float | None:
    """JSON has no nan: an undefined value is null."""
    return None if value is None or not math.isfinite(value) else float(value)
