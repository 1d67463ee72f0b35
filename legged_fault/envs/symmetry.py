"""The task's left-right mirror: reflection through the world's x-z plane, which swaps the left and
right legs and turns the trunk's yaw psi into -psi.

Every observation column and action maps to one column of the mirrored state, possibly negated,
so a mirror is a permutation with signs. PPO's symmetry augmentation (rsl-rl's Symmetry extension,
after Mittal et al., ICRA 2024) trains on both halves of the mirrored batch; with it a skill learnt
on one side (walking on a locked front-left calf) serves the other. Each observation term names its
mirror (`ObsTerm.mirror`), one of the functions below.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_fault.config import ConfigError
from legged_fault.envs.robot import JOINT_NAMES, joint_index


@dataclass
class ColumnMirror:
    """mirrored[..., i] = sign[i] * x[..., perm[i]]."""

    perm: torch.Tensor
    sign: torch.Tensor

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return x.index_select(-1, self.perm).mul_(self.sign)

    @staticmethod
    def of(perm: list[int], sign: list[float], device) -> ColumnMirror:
        return ColumnMirror(torch.tensor(perm, device=device), torch.tensor(sign, dtype=torch.float32, device=device))

    @staticmethod
    def concat(parts: list[ColumnMirror]) -> ColumnMirror:
        offsets = torch.tensor([0] + [len(p.perm) for p in parts[:-1]]).cumsum(0).tolist()
        return ColumnMirror(torch.cat([p.perm + o for p, o in zip(parts, offsets)]), torch.cat([p.sign for p in parts]))


@dataclass
class TaskMirror:
    obs: dict[str, ColumnMirror]  # per observation group
    actions: ColumnMirror


def vector(env) -> ColumnMirror:
    """A polar vector (velocity, gravity, force): (x, y, z) -> (x, -y, z)."""
    return ColumnMirror.of([0, 1, 2], [1, -1, 1], env.device)


def axial(env) -> ColumnMirror:
    """An axial vector (angular velocity): (x, y, z) -> (-x, y, -z)."""
    return ColumnMirror.of([0, 1, 2], [-1, 1, -1], env.device)


def command(env) -> ColumnMirror:
    """(v_x, v_y, w_yaw) -> (v_x, -v_y, -w_yaw)."""
    return ColumnMirror.of([0, 1, 2], [1, -1, -1], env.device)


_MIRROR_LEG = {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL"}


def _leg_perm() -> list[int]:
    """Each joint's column in the mirror: the same joint of the other side's leg."""
    return [joint_index(f"{_MIRROR_LEG[name[:2]]}{name[2:]}") for name in JOINT_NAMES]


def legs(env) -> ColumnMirror:
    """A per-joint flag (the fault vector): the left and right legs swap."""
    return ColumnMirror.of(_leg_perm(), [1.0] * len(JOINT_NAMES), env.device)


def joints(env) -> ColumnMirror:
    """Joint angles, velocities and actions relative to the default pose: the legs swap and the hip
    (abduction) angles change sign; thigh and calf axes point along y and keep theirs."""
    perm = _leg_perm()
    sign = [-1.0 if name.endswith("_hip") else 1.0 for name in JOINT_NAMES]
    default = env.default_joint_pos.cpu()
    mirrored = default[perm] * torch.tensor(sign)
    if not torch.allclose(mirrored, default, atol=1e-6):
        raise ConfigError(f"the mirror needs a left-right symmetric robot.default_joint_pos (hips +-a, the rest "
                          f"equal left and right); got {default.tolist()}")
    return ColumnMirror.of(perm, sign, env.device)


def scan(env) -> ColumnMirror:
    """The height scan: each point reads the value of the point at the same x and -y."""
    points = env.scan_points.cpu()
    target = points * torch.tensor([1.0, -1.0])
    dist, perm = (target[:, None] - points[None]).norm(dim=-1).min(dim=1)
    if dist.max() > 1e-5:
        raise ConfigError("the mirror needs a height-scan grid symmetric in y (observations.scan_y = (-a, a, n))")
    return ColumnMirror.of(perm.tolist(), [1.0] * len(perm), env.device)
