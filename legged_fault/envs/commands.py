"""Velocity commands (vx, vy, yaw rate), resampled per env on a timer."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_fault.config import ConfigError, check_positive, check_range, check_share


@dataclass
class CommandCfg:
    # DreamWaQ: vx, vy, yaw in [-1, 1], resampled every 10 s
    lin_vel_x: tuple[float, float] = (-1.0, 1.0)  # m/s
    lin_vel_y: tuple[float, float] = (-1.0, 1.0)  # m/s
    yaw_rate: tuple[float, float] = (-1.0, 1.0)  # rad/s
    resample_time: float = 10.0  # s
    # commands slower than this are set to zero (standing still is part of the task, as in legged_gym)
    min_lin_speed: float = 0.2
    # this share of the drawn commands walks straight ahead (vx ~ U(0, lin_vel_x max), vy = yaw = 0),
    # the command of the paper's evaluation and of most deployment; 0: every command from the box above
    forward_share: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lin_vel_x", "lin_vel_y", "yaw_rate"):
            check_range(f"commands.{name}", getattr(self, name))
        check_positive("commands.resample_time", self.resample_time)
        check_share("commands.forward_share", self.forward_share)
        if self.forward_share > 0 and not self.lin_vel_x[1] > 0:
            raise ConfigError(f"commands.forward_share {self.forward_share} needs commands.lin_vel_x max > 0, "
                              f"got {self.lin_vel_x}")


def parse_command(text: str) -> tuple[float, float, float]:
    """`vx,vy,yaw` from the command line."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise ConfigError(f"command {text!r} must be three numbers vx,vy,yaw (m/s, m/s, rad/s), e.g. 1.0,0,0")
    return values  # type: ignore[return-value]


class VelocityCommands:
    def __init__(self, cfg: CommandCfg, num_envs: int, device: torch.device, generator: torch.Generator):
        self.cfg = cfg
        self.command = torch.zeros(num_envs, 3, device=device)
        self.fixed: torch.Tensor | None = None
        self._timer = torch.zeros(num_envs, device=device)
        self._gen = generator

    def fix(self, command: tuple[float, float, float] | None) -> None:
        """Hold every env at one command (evaluation), or None to sample again."""
        self.fixed = None if command is None else torch.tensor(command, device=self.command.device)
        if self.fixed is not None:
            self.command[:] = self.fixed

    def resample(self, env_ids: torch.Tensor) -> None:
        n = len(env_ids)
        if n == 0:
            return
        self._timer[env_ids] = 0.0
        if self.fixed is not None:
            self.command[env_ids] = self.fixed
            return
        lows = torch.tensor([self.cfg.lin_vel_x[0], self.cfg.lin_vel_y[0], self.cfg.yaw_rate[0]],
                            device=self.command.device)
        highs = torch.tensor([self.cfg.lin_vel_x[1], self.cfg.lin_vel_y[1], self.cfg.yaw_rate[1]],
                             device=self.command.device)
        u = torch.rand(n, 3, device=self.command.device, generator=self._gen)
        cmd = lows + (highs - lows) * u
        if self.cfg.forward_share > 0:  # drawn only then, so that 0 keeps the generator's sequence
            forward = torch.rand(n, device=self.command.device, generator=self._gen) < self.cfg.forward_share
            cmd[forward, 0] = self.cfg.lin_vel_x[1] * u[forward, 0]
            cmd[forward, 1:] = 0.0
        slow = cmd[:, :2].norm(dim=1) < self.cfg.min_lin_speed
        cmd[slow, :2] = 0.0
        self.command[env_ids] = cmd

    def update(self, dt: float) -> None:
        self._timer += dt
        due = (self._timer >= self.cfg.resample_time).nonzero().flatten()
        self.resample(due)
