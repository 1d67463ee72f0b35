"""Pushes: random horizontal forces on the trunk, the disturbance d_t of paper eq. (2)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_fault.config import ConfigError


@dataclass
class PushCfg:
    enabled: bool = True
    max_force: float = 60.0  # N: about a 1 m/s velocity kick over 0.2 s for a 12.7 kg Go1
    duration: float = 0.2  # s
    interval: tuple[float, float] = (4.0, 8.0)  # s between pushes, uniform

    def __post_init__(self) -> None:
        if self.max_force < 0 or self.duration <= 0 or not 0 < self.interval[0] <= self.interval[1]:
            raise ConfigError(f"pushes: need max_force >= 0, duration > 0 and 0 < interval min <= max; got "
                              f"{self.max_force}, {self.duration}, {self.interval}")


class Pushes:
    def __init__(self, cfg: PushCfg, num_envs: int, device: torch.device, generator: torch.Generator):
        self.cfg, self._gen = cfg, generator
        self.force = torch.zeros(num_envs, 3, device=device)  # world frame, N
        self._next = torch.zeros(num_envs, device=device)  # s until the next push starts
        self._left = torch.zeros(num_envs, device=device)  # s of the current push left
        self.reset(torch.arange(num_envs, device=device))

    def _u(self, n: int) -> torch.Tensor:
        return torch.rand(n, device=self.force.device, generator=self._gen)

    def reset(self, env_ids: torch.Tensor) -> None:
        lo, hi = self.cfg.interval
        self._next[env_ids] = lo + (hi - lo) * self._u(len(env_ids))
        self._left[env_ids] = 0.0
        self.force[env_ids] = 0.0

    def update(self, dt: float) -> bool:
        """Advance the timers; True if the forces changed (and must be sent to the simulator)."""
        if not self.cfg.enabled:
            return False
        self._next -= dt
        self._left -= dt
        ending = (self._left <= 0) & (self.force != 0).any(1)
        starting = (self._next <= 0).nonzero().flatten()
        changed = bool(ending.any()) or len(starting) > 0
        self.force[ending] = 0.0
        if len(starting):
            n = len(starting)
            angle = 2 * torch.pi * self._u(n)
            magnitude = self.cfg.max_force * self._u(n)
            self.force[starting, 0] = magnitude * torch.cos(angle)
            self.force[starting, 1] = magnitude * torch.sin(angle)
            self._left[starting] = self.cfg.duration
            lo, hi = self.cfg.interval
            self._next[starting] = lo + (hi - lo) * self._u(n)
        return changed
