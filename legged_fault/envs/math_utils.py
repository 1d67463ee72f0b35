"""Rotations for (N, 4) w, x, y, z quaternions, as MuJoCo stores them."""

from __future__ import annotations

import torch

# R(q) of a unit quaternion is linear in the outer product q q^T: R.flatten() = (q q^T).flatten() @ M + I.
# One small matrix product then gives every env's rotation (fewer tensor ops than term by term).
_TERMS = {  # R[i][j] - I[i][j] = sum of coefficient x q_a q_b, indices w=0 x=1 y=2 z=3
    (0, 0): ((-2, 2, 2), (-2, 3, 3)), (0, 1): ((2, 1, 2), (-2, 0, 3)), (0, 2): ((2, 1, 3), (2, 0, 2)),
    (1, 0): ((2, 1, 2), (2, 0, 3)), (1, 1): ((-2, 1, 1), (-2, 3, 3)), (1, 2): ((2, 2, 3), (-2, 0, 1)),
    (2, 0): ((2, 1, 3), (-2, 0, 2)), (2, 1): ((2, 2, 3), (2, 0, 1)), (2, 2): ((-2, 1, 1), (-2, 2, 2)),
}
_QUAT_OUTER_TO_MAT = torch.zeros(16, 9)
for (i, j), terms in _TERMS.items():
    for coefficient, a, b in terms:
        _QUAT_OUTER_TO_MAT[4 * a + b, 3 * i + j] = coefficient
_IDENTITY = torch.eye(3).flatten()


def rotation_matrix(quat: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) body-to-world rotation of unit quaternions (N, 4): v_world = R v_body."""
    m = _QUAT_OUTER_TO_MAT.to(quat.device, quat.dtype)
    outer = (quat[:, :, None] * quat[:, None, :]).view(-1, 16)
    return torch.addmm(_IDENTITY.to(quat.device, quat.dtype), outer, m).view(-1, 3, 3)


def yaw_quat(angle: torch.Tensor) -> torch.Tensor:
    half = 0.5 * angle
    zero = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zero, zero, torch.sin(half)], -1)
