"""Observation terms (paper eqs. 1 and 2): small functions of the task state, scaled and noised by config.

The scales and noise levels are legged_gym's, as DreamWaQ uses them: noise is uniform in
+-noise (physical units) times the term's scale, so a noise of 0.2 rad/s on the angular
velocity is 0.05 after its scale 0.25.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from legged_fault.config import ConfigError
from legged_fault.envs import symmetry
from legged_fault.envs.symmetry import ColumnMirror


def base_ang_vel(env) -> torch.Tensor:
    return env.base_ang_vel


def projected_gravity(env) -> torch.Tensor:
    return env.projected_gravity


def velocity_command(env) -> torch.Tensor:
    return env.commands.command


def joint_pos_rel(env) -> torch.Tensor:
    return env.joint_pos - env.default_joint_pos


def joint_vel(env) -> torch.Tensor:
    return env.joint_vel


def last_action(env) -> torch.Tensor:
    return env.actions


def base_lin_vel(env) -> torch.Tensor:
    return env.base_lin_vel


def fault_vector(env) -> torch.Tensor:
    return env.faults.vector


def push_force(env) -> torch.Tensor:
    return env.pushes.force


def height_scan(env) -> torch.Tensor:
    """Trunk height above the terrain at the scan points, relative to the standing height."""
    return env.base_pos[:, 2:3] - env.cfg.base_height_target - env.scan_heights


@dataclass(frozen=True)
class ObsTerm:
    func: Callable[[object], torch.Tensor]
    scale: float | tuple[float, ...] = 1.0
    noise: float = 0.0  # uniform +-noise in the term's own units, before scaling
    clip: float | None = None
    # how the term maps under the left-right mirror (a function of envs/symmetry.py); None: it has none
    mirror: Callable[[object], ColumnMirror] | None = None


def policy_terms() -> dict[str, ObsTerm]:
    """o_t of paper eq. (1): 45 values."""
    return {
        "base_ang_vel": ObsTerm(base_ang_vel, 0.25, noise=0.2, mirror=symmetry.axial),
        "projected_gravity": ObsTerm(projected_gravity, 1.0, noise=0.05, mirror=symmetry.vector),
        "command": ObsTerm(velocity_command, (2.0, 2.0, 0.25), mirror=symmetry.command),
        "joint_pos": ObsTerm(joint_pos_rel, 1.0, noise=0.01, mirror=symmetry.joints),
        "joint_vel": ObsTerm(joint_vel, 0.05, noise=1.5, mirror=symmetry.joints),
        "last_action": ObsTerm(last_action, 1.0, mirror=symmetry.joints),
    }


def privileged_terms() -> dict[str, ObsTerm]:
    """What the critic sees beyond a clean o_t (paper eq. 2): v_t, f_t, d_t, h_t."""
    return {
        "base_lin_vel": ObsTerm(base_lin_vel, 2.0, mirror=symmetry.vector),
        "fault": ObsTerm(fault_vector, 1.0, mirror=symmetry.legs),
        "push_force": ObsTerm(push_force, 0.01, mirror=symmetry.vector),  # N -> about unit scale at the 60 N default
        "height_scan": ObsTerm(height_scan, 5.0, clip=1.0, mirror=symmetry.scan),
    }


@dataclass
class ObservationCfg:
    # H frames o_t..o_{t-H+1} for the estimator: the paper's [o_t, ..., o_{t-N}] with N = 5 (the
    # ftnet variant reads 50, runners/variants.py)
    history_length: int = 6
    noise: bool = True
    noise_level: float = 1.0  # multiplies every term's noise
    # height scan: 17 x 11 points, 0.1 m apart, yaw-aligned around the trunk, each reading the nearest
    # heightfield sample (legged_gym)
    scan_x: tuple[float, float, int] = (-0.8, 0.8, 17)
    scan_y: tuple[float, float, int] = (-0.5, 0.5, 11)
    policy: dict[str, ObsTerm] = field(default_factory=policy_terms)
    privileged: dict[str, ObsTerm] = field(default_factory=privileged_terms)

    def __post_init__(self) -> None:
        if self.history_length < 1:
            raise ConfigError(f"observations.history_length must be >= 1, got {self.history_length}")
        if self.noise_level < 0:
            raise ConfigError(f"observations.noise_level must be >= 0, got {self.noise_level}")


class ObservationGroup:
    """A group's terms, concatenated; scale, noise and clip then act column-wise on the whole group
    (a few tensor ops per step instead of several per term)."""

    def __init__(self, terms: dict[str, ObsTerm], env, noise_level: float):
        self.names, self.terms = list(terms), list(terms.values())
        self.dims = dims = [term.func(env).shape[1] for term in self.terms]
        device = env.device

        def columns(values) -> torch.Tensor:
            return torch.cat([torch.as_tensor(v, dtype=torch.float32, device=device).expand(d).clone()
                              for v, d in zip(values, dims)])

        self.scale = columns([term.scale for term in self.terms])
        # uniform noise +-noise x scale, drawn as u in [-1, 1) times this amplitude
        self.noise = columns([term.noise * noise_level for term in self.terms]) * self.scale
        self.noisy = bool((self.noise > 0).any())
        clips = [term.clip for term in self.terms]
        self.clip = None
        if any(c is not None for c in clips):
            limit = columns([float("inf") if c is None else c for c in clips])
            self.clip = (-limit, limit)

    def mirror(self, env) -> ColumnMirror:
        """The group's columns under the left-right mirror."""
        missing = [name for name, term in zip(self.names, self.terms) if term.mirror is None]
        if missing:
            raise ConfigError(f"observation terms {missing} name no ObsTerm.mirror; the mirror augmentation "
                              f"needs one per term (see legged_fault/envs/symmetry.py)")
        parts = [term.mirror(env) for term in self.terms]
        for name, part, dim in zip(self.names, parts, self.dims):
            if len(part.perm) != dim:
                raise ConfigError(f"observation term {name!r} has {dim} columns, its mirror maps {len(part.perm)}")
        return ColumnMirror.concat(parts)

    def __call__(self, env, rows: torch.Tensor | None = None,
                 generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(clean, noisy) observations of all envs or of `rows`; noisy is clean without a generator."""
        values = [term.func(env) if rows is None else term.func(env)[rows] for term in self.terms]
        scaled = torch.cat(values, dim=1).mul_(self.scale)
        noisy = scaled
        if generator is not None and self.noisy:
            u = torch.empty_like(scaled).uniform_(-1.0, 1.0, generator=generator)
            noisy = torch.addcmul(scaled, u, self.noise)
        if self.clip is not None:
            scaled = scaled.clamp_(*self.clip)
            noisy = scaled if noisy is scaled else noisy.clamp_(*self.clip)
        return scaled, noisy


def scan_grid(cfg: ObservationCfg, device: torch.device) -> torch.Tensor:
    """(P, 2) scan points in the trunk's yaw frame."""
    x = torch.linspace(*cfg.scan_x[:2], cfg.scan_x[2], device=device)
    y = torch.linspace(*cfg.scan_y[:2], cfg.scan_y[2], device=device)
    gx, gy = torch.meshgrid(x, y, indexing="ij")
    return torch.stack([gx.flatten(), gy.flatten()], -1)


class History:
    """The last H observations per env, newest first, flattened to (N, H * D)."""

    def __init__(self, num_envs: int, length: int, dim: int, device: torch.device):
        self.buffer = torch.zeros(num_envs, length, dim, device=device)

    def push(self, obs: torch.Tensor) -> None:
        self.buffer = torch.cat([obs[:, None], self.buffer[:, :-1]], dim=1)

    def fill(self, env_ids: torch.Tensor, obs: torch.Tensor) -> None:
        """At a reset, every frame of the history is the first observation (out of place: the
        previous buffer may have been handed out as an observation)."""
        self.buffer = self.buffer.index_put((env_ids,), obs[:, None].expand(-1, self.buffer.shape[1], -1))

    def flat(self) -> torch.Tensor:
        return self.buffer.reshape(self.buffer.shape[0], -1)
