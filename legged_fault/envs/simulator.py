"""The backend-neutral batched simulator: its config and the interface every backend implements.

A backend steps N Go1 robots together under the paper's PD law: the policy sets joint
targets q_des at 50 Hz, the PD runs at every 5 ms physics step (decimation 4):

    tau = s * k_tau * clip(Kp' (clip(q_des, lo, hi) - q) - Kd' qdot, -limit, limit)

where Kp', Kd' carry the per-env gain factors, s the per-env motor strength and k_tau the
per-joint torque scale (a weakened motor); [lo, hi] are per-joint target bounds (a locked
joint). State is exposed as (N, ...) torch tensors on the backend's device, so the task
above runs unchanged on the CPU backend here and on a GPU backend. The task reads it packed
(`state()`, STATE_LAYOUT): one float32 row per env, which reaches the task's device in one copy.
"""

from __future__ import annotations

import importlib
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import torch

from legged_fault.config import ConfigError, check_choice, check_positive, check_range
from legged_fault.envs.robot import RobotCfg


@dataclass
class PhysicsRandomizationCfg:
    """Per-env physical variation, each drawn uniformly from (min, max) at start-up.

    Defaults are the nominal robot (no variation); the task config widens them
    (legged_gym-style ranges, docs/task.md).
    """

    foot_friction: tuple[float, float] = (0.8, 0.8)  # the feet set the contact friction
    added_trunk_mass: tuple[float, float] = (0.0, 0.0)  # kg
    trunk_com_offset: tuple[float, float] = (0.0, 0.0)  # m, drawn per axis
    motor_strength: tuple[float, float] = (1.0, 1.0)  # scales torque after the clip
    kp_factor: tuple[float, float] = (1.0, 1.0)
    kd_factor: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name, lo_hi in vars(self).items():
            check_range(f"randomization.{name}", lo_hi)
        for name in ("foot_friction", "motor_strength", "kp_factor", "kd_factor"):
            if getattr(self, name)[0] < 0:
                raise ConfigError(f"randomization.{name} must be >= 0, got {getattr(self, name)}")


CONES = ("pyramidal", "elliptic")
CONDIMS = (3, 4, 6)


@dataclass
class ContactCfg:
    # Chosen by measurement (docs/simulator.md, "Contact settings"): the pyramidal cone at impratio 1
    # is the fastest; condim 3 (sliding friction only) suffices for point feet.
    cone: str = "pyramidal"
    impratio: float = 1.0
    condim: int = 3

    def __post_init__(self) -> None:
        check_choice("contact.cone", self.cone, CONES)
        if self.condim not in CONDIMS:
            raise ConfigError(f"contact.condim {self.condim} is unknown; allowed: {CONDIMS}")
        check_positive("contact.impratio", self.impratio)


# simulator backends by name, each its class's import path (resolved when built, as rsl-rl resolves
# its plugins): a new backend is one file and one entry here
BACKENDS = {"mujoco_cpu": "legged_fault.envs.mujoco_cpu:MujocoCpuSimulator"}


@dataclass
class SimCfg:
    backend: str = "mujoco_cpu"  # a key of BACKENDS
    num_envs: int = 1024
    threads: int = 0  # 0: every CPU core
    decimation: int = 4  # physics steps per policy step: 200 Hz PD under a 50 Hz policy
    timestep: float = 0.005
    # Torque-speed envelope (DC-motor style, tau_max = limit (1 - qdot / v_max)): off, as in the paper.
    torque_speed_envelope: bool = False
    # An env whose joint or base speed passes this (rad/s, m/s) is reported unstable.
    max_speed: float = 100.0
    robot: RobotCfg = field(default_factory=RobotCfg)
    contact: ContactCfg = field(default_factory=ContactCfg)
    randomization: PhysicsRandomizationCfg = field(default_factory=PhysicsRandomizationCfg)

    def __post_init__(self) -> None:
        check_choice("sim.backend", self.backend, BACKENDS)
        if not (isinstance(self.num_envs, int) and self.num_envs > 0):
            raise ConfigError(f"num_envs must be a positive integer, got {self.num_envs}")
        if self.threads < 0:
            raise ConfigError(f"threads must be >= 0 (0 = all cores), got {self.threads}")
        if self.decimation < 1:
            raise ConfigError(f"decimation must be >= 1, got {self.decimation}")
        check_positive("timestep", self.timestep)
        check_positive("max_speed", self.max_speed)


# The fields the task reads after a step, side by side in one float32 row per env (`Simulator.state`):
# name -> shape per env. `unstable` is 1 where the env went unstable in the last step.
STATE_LAYOUT = {
    "qpos": (19,), "qvel": (18,), "foot_pos": (4, 3), "foot_vel": (4, 3), "foot_force": (4,),
    "body_contact_force": (5,), "joint_torque": (12,), "joint_targets": (12,), "unstable": (),
}
STATE_WIDTH = sum(math.prod(shape) for shape in STATE_LAYOUT.values())


def unpack_state(packed: torch.Tensor) -> dict[str, torch.Tensor]:
    """(n, STATE_WIDTH) rows -> STATE_LAYOUT's fields as views of them ((n, *shape) each)."""
    fields, start = {}, 0
    for name, shape in STATE_LAYOUT.items():
        width = math.prod(shape)
        fields[name] = packed[:, start : start + width].view(-1, *shape)
        start += width
    return fields


class Simulator(ABC):
    """N robots stepped together. Tensors are (N, ...) on `device`; quaternions are w, x, y, z."""

    num_envs: int
    device: torch.device
    decimation: int
    physics_dt: float

    @property
    def dt(self) -> float:
        """The policy step, s."""
        return self.decimation * self.physics_dt

    # --- state (live views: copy what must survive the next step) ---
    @property
    @abstractmethod
    def qpos(self) -> torch.Tensor:
        """(N, 19): base position (world), base quaternion, 12 joint angles."""

    @property
    @abstractmethod
    def qvel(self) -> torch.Tensor:
        """(N, 18): base linear velocity (world), base angular velocity (body), 12 joint rates."""

    @property
    @abstractmethod
    def foot_pos(self) -> torch.Tensor:
        """(N, 4, 3) world positions of the foot centres at the start of the last physics step."""

    @property
    @abstractmethod
    def foot_vel(self) -> torch.Tensor:
        """(N, 4, 3) world velocities of the foot centres at the start of the last physics step."""

    @property
    @abstractmethod
    def foot_force(self) -> torch.Tensor:
        """(N, 4) normal contact force on each foot during the last physics step, N."""

    @property
    @abstractmethod
    def body_contact_force(self) -> torch.Tensor:
        """(N, 5) normal contact force on the trunk and the four knees during the last step, N."""

    @property
    @abstractmethod
    def imu_acc(self) -> torch.Tensor:
        """(N, 3) accelerometer reading in the IMU frame during the last physics step, m/s^2."""

    @property
    @abstractmethod
    def joint_torque(self) -> torch.Tensor:
        """(N, 12) torque applied at each joint in the last physics step (after faults), N m."""

    @property
    @abstractmethod
    def joint_targets(self) -> torch.Tensor:
        """(N, 12) q_des the PD tracked in the last step, after the target bounds (a locked joint's clip)."""

    @abstractmethod
    def state(self) -> torch.Tensor:
        """(N, STATE_WIDTH) float32: every STATE_LAYOUT field now, packed (unpack_state). One buffer,
        rewritten by the next call; pinned host memory where the backend was built with pin_memory."""

    # --- commands ---
    @abstractmethod
    def step(self, joint_targets: torch.Tensor) -> torch.Tensor:
        """Run `decimation` physics steps toward (N, 12) targets q_des.

        Returns the (N,) bool mask of envs that went unstable (non-finite, faster than
        max_speed, or flagged by the engine); the caller resets them, the rest step on.
        """

    @abstractmethod
    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Put envs `env_ids` in the given states (zero contact history); others are untouched."""

    @abstractmethod
    def set_torque_scale(self, env_ids: torch.Tensor, scale: torch.Tensor) -> None:
        """(n, 12) k_tau per joint, applied after the torque limit clip (1 = healthy)."""

    @abstractmethod
    def set_target_bounds(self, env_ids: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> None:
        """(n, 12) bounds that q_des is clipped into (a locked joint: q_cen +- q_thr)."""

    @abstractmethod
    def set_push_force(self, force: torch.Tensor) -> None:
        """(N, 3) world-frame force on the trunk's centre of mass, held until changed, N."""

    @abstractmethod
    def resample_physics(self, env_ids: torch.Tensor, seed: int | None = None) -> None:
        """Draw new physical variation for envs `env_ids` from the configured ranges; with `seed`,
        from a generator of that seed, so that equal seeds give the same draws for as many envs."""

    @abstractmethod
    def standing_state(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(qpos, qvel) of n robots in the default pose at spawn height above the origin."""

    @property
    def joint_pos(self) -> torch.Tensor:
        return self.qpos[:, 7:]

    @property
    def joint_vel(self) -> torch.Tensor:
        return self.qvel[:, 6:]

    @property
    def base_pos(self) -> torch.Tensor:
        return self.qpos[:, :3]

    @property
    def base_quat(self) -> torch.Tensor:
        return self.qpos[:, 3:7]

    @property
    def base_lin_vel_world(self) -> torch.Tensor:
        return self.qvel[:, :3]

    @property
    def base_ang_vel(self) -> torch.Tensor:
        return self.qvel[:, 3:6]


def make_simulator(cfg: SimCfg, terrain=None, seed: int = 0, pin_memory: bool = False) -> Simulator:
    """Build the backend `cfg.backend` on a terrain (default: a flat plane); `seed` seeds its physical
    variation (the task passes its own); `pin_memory` keeps a host backend's packed state
    page-locked, for a task on a CUDA device (faster copies there)."""
    module, name = BACKENDS[cfg.backend].split(":")
    return getattr(importlib.import_module(module), name)(cfg, terrain, seed, pin_memory)
