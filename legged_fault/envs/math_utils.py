"""Rotations for (N, 4) w, x, y, z quaternions, as MuJoCo stores them."""

from __future__ import annotations

import torch


def rotate_inverse(quat: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
    """Express world-frame vectors (N, ..., 3) in the body frame of `quat` (N, 4)."""
    w = quat[:, 0].reshape(-1, *([1] * (vec.dim() - 2)), 1)
    u = quat[:, 1:].reshape(-1, *([1] * (vec.dim() - 2)), 3)
    # v' = v - 2w (u x v) + 2 u x (u x v): the conjugate rotation
    uv = torch.cross(u.expand_as(vec), vec, dim=-1)
    return vec - 2.0 * w * uv + 2.0 * torch.cross(u.expand_as(vec), uv, dim=-1)


def yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quat(angle: torch.Tensor) -> torch.Tensor:
    half = 0.5 * angle
    zero = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zero, zero, torch.sin(half)], -1)
