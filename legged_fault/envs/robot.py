"""The Unitree Go1: joint order, default pose, PD gains and limits (docs/go1.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from legged_fault import RESOURCES
from legged_fault.config import ConfigError, check_positive

LEGS = ("FL", "FR", "RL", "RR")
JOINT_KINDS = ("hip", "thigh", "calf")
# The paper's fault-vector order: FL, FR, RL, RR x hip, thigh, calf (index 5 = FR calf).
JOINT_NAMES = tuple(f"{leg}_{kind}" for leg in LEGS for kind in JOINT_KINDS)
GO1_XML = RESOURCES / "robots" / "go1" / "go1.xml"


def _per_leg(hip: float, thigh: float, calf: float) -> tuple[float, ...]:
    return (hip, thigh, calf) * len(LEGS)


@dataclass
class RobotCfg:
    model_path: str = str(GO1_XML)
    # legged_gym-style Go1 standing pose: hips +-0.1 (left/right), thighs 0.8 front / 1.0 rear
    default_joint_pos: tuple[float, ...] = (0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5)
    spawn_height: float = 0.34
    kp: float = 28.5  # paper: N m / rad, at 200 Hz
    kd: float = 0.72  # paper: N m s / rad
    torque_limits: tuple[float, ...] = _per_leg(23.7, 23.7, 35.55)  # N m, Unitree
    velocity_limits: tuple[float, ...] = _per_leg(30.1, 30.1, 20.06)  # rad/s, Unitree
    armature: float = 0.01  # kg m^2, as in published MuJoCo Go1 models
    damping: float = 0.0  # adds to Kd: zero as in the paper's Isaac Gym setting
    frictionloss: float = 0.0

    def __post_init__(self) -> None:
        if not Path(self.model_path).is_file():
            raise ConfigError(f"robot.model_path: cannot read model file {self.model_path!r}")
        for name in ("default_joint_pos", "torque_limits", "velocity_limits"):
            if len(getattr(self, name)) != len(JOINT_NAMES):
                raise ConfigError(f"robot.{name} needs {len(JOINT_NAMES)} values, one per joint {JOINT_NAMES}")
        for name in ("kp", "spawn_height"):
            check_positive(f"robot.{name}", getattr(self, name))
        for name in ("kd", "armature", "damping", "frictionloss"):
            if getattr(self, name) < 0:
                raise ConfigError(f"robot.{name} must be >= 0, got {getattr(self, name)}")


def joint_index(name: str) -> int:
    """Index of a joint in the paper's order, from `FR_calf` style names."""
    if name not in JOINT_NAMES:
        raise ConfigError(f"unknown joint {name!r}; allowed: {', '.join(JOINT_NAMES)}")
    return JOINT_NAMES.index(name)


__all__ = ["GO1_XML", "JOINT_KINDS", "JOINT_NAMES", "LEGS", "RobotCfg", "joint_index"]
