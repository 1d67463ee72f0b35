"""Small task envs for the tests: flat ground, one thread, nominal physics, no pushes unless asked."""

from __future__ import annotations

import torch

from legged_fault.envs.disturbances import PushCfg
from legged_fault.envs.faults import parse_scenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from legged_fault.envs.simulator import PhysicsRandomizationCfg
from legged_fault.envs.terrain import TerrainCfg


def task_cfg(num_envs: int = 8, *, robot=None, nominal: bool = True, decimation: int = 4, **fields) -> TaskCfg:
    """A TaskCfg for tests; `fields` replace TaskCfg fields (pushes default to off)."""
    fields.setdefault("pushes", PushCfg(enabled=False))
    fields.setdefault("terrain", TerrainCfg(preset="flat"))
    cfg = TaskCfg(**fields)
    cfg.sim.num_envs, cfg.sim.threads, cfg.sim.decimation = num_envs, 1, decimation
    if nominal:
        cfg.sim.randomization = PhysicsRandomizationCfg()
    if robot is not None:
        cfg.sim.robot = robot
    return cfg


def hold_in_air(env: FaultLocomotionEnv) -> None:
    """Put every robot back at the pose the `held_robot` weld holds (spawns are at tile centres)."""
    qpos, qvel = env.sim.standing_state(env.num_envs)
    env.sim.reset(torch.arange(env.num_envs), qpos, qvel)


def turn_over(env: FaultLocomotionEnv, env_id: int) -> None:
    """Put robot `env_id` upside down (turned about x) at its standing height: it falls on the next step."""
    qpos, qvel = env.sim.standing_state(1)
    qpos[0, 3:7] = qpos.new_tensor([0.0, 1.0, 0.0, 0.0])  # w, x, y, z
    env.sim.reset(torch.tensor([env_id]), qpos, qvel)


def force(env: FaultLocomotionEnv, specs: list[str], onset: float = 0.0) -> None:
    """Give every env the scenario `specs` (as on the command line) and start new episodes."""
    env.force_faults(parse_scenario(specs, onset, env.joint_ranges.cpu()))
    env.reset_envs(torch.arange(env.num_envs))


def random_actions(steps: int, num_envs: int, seed: int = 0) -> torch.Tensor:
    """(steps, N, 12) actions uniform in [-1, 1], as the `random` rollout policy draws them."""
    g = torch.Generator().manual_seed(seed)
    return 2 * torch.rand(steps, num_envs, 12, generator=g) - 1
