"""The terrain curriculum (docs/task.md): each env walks one column of tiles, level by level.

At each reset an env moves up a level if it walked more than half a tile, down if it covered less
than half its commanded distance; an env promoted past the top level gets a random level, so the
best robots keep revisiting the whole range instead of piling up on the last row.
"""

from __future__ import annotations

import torch

from legged_fault.config import ConfigError
from legged_fault.envs.terrain import Terrain, check_level


class TerrainCurriculum:
    """Per-env (level, column) on a Terrain's tile grid, and the spawn origins they give.

    Env i keeps column `i * num_columns // num_envs` for good (contiguous blocks of envs per column,
    as in legged_gym). Initial levels are drawn uniformly from 0..max_init_level; the default 0
    starts every robot on the easiest row, which suits the paper's fault curriculum that also
    starts easy (a robot that walks well climbs one level per episode).
    """

    def __init__(self, terrain: Terrain, num_envs: int, max_init_level: int = 0, seed: int = 0,
                 device: torch.device | str = "cpu") -> None:
        if num_envs < 1:
            raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
        check_level(max_init_level, terrain.num_levels)
        self.num_levels = terrain.num_levels
        self.tile_size = terrain.tile_size
        self.device = torch.device(device)
        self._generator = torch.Generator().manual_seed(seed)  # on the CPU: draws are then the same on any device
        self._tile_origin = torch.as_tensor(terrain.tile_origin, dtype=torch.float32, device=self.device)
        self.column = (torch.arange(num_envs) * terrain.num_columns // num_envs).to(self.device)
        self.level = self._draw(num_envs, max_init_level + 1)

    def place(self, env_ids: torch.Tensor, max_level: int, seed: int) -> None:
        """Give envs `env_ids` the columns and levels (0..max_level, from a generator of `seed`)
        that as many envs of a curriculum of their own would start with."""
        check_level(max_level, self.num_levels)
        n, num_columns = len(env_ids), self._tile_origin.shape[1]
        env_ids = env_ids.to(self.device)
        self.column[env_ids] = (torch.arange(n) * num_columns // n).to(self.device)
        draw = torch.Generator().manual_seed(seed)
        self.level[env_ids] = torch.randint(0, max_level + 1, (n,), generator=draw).to(self.device)

    def _draw(self, n: int, high: int) -> torch.Tensor:
        return torch.randint(0, high, (n,), generator=self._generator).to(self.device)

    @property
    def levels(self) -> torch.Tensor:
        """Each env's level (long, (num_envs,)), for logging."""
        return self.level

    @property
    def mean_level(self) -> float:
        return float(self.level.float().mean())

    def origins(self, env_ids: torch.Tensor | None = None) -> torch.Tensor:
        """Spawn positions (n, 3): the centre of each env's tile, at its platform's height."""
        if env_ids is None:
            return self._tile_origin[self.level, self.column]
        return self._tile_origin[self.level[env_ids], self.column[env_ids]]

    def update(self, env_ids: torch.Tensor, distance_walked: torch.Tensor, commanded_distance: torch.Tensor) -> None:
        """Move the envs being reset: distances (n,) in metres over the episode just ended."""
        env_ids = env_ids.to(self.device)
        distance_walked = distance_walked.to(self.device)
        up = distance_walked > self.tile_size / 2
        down = (distance_walked < commanded_distance.to(self.device) / 2) & ~up
        level = self.level[env_ids] + up.long() - down.long()
        past_top = level >= self.num_levels
        level = torch.where(past_top, self._draw(len(env_ids), self.num_levels), level.clamp(min=0))
        self.level[env_ids] = level

    def state_dict(self) -> dict:
        return {"level": self.level.clone()}

    def load_state_dict(self, state: dict) -> None:
        """Levels of another number of envs are ignored (checkpoints of the retired per-fault levels
        also hold `kept`, which the shared level replaces)."""
        if state["level"].shape == self.level.shape:
            self.level[:] = state["level"].to(self.device)


__all__ = ["TerrainCurriculum"]
