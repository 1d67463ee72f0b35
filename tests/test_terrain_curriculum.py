"""The terrain curriculum: promotion after a long walk, demotion after a short one, the top wraps."""

from __future__ import annotations

import pytest
import torch

from legged_fault.config import ConfigError
from legged_fault.envs.terrain import Terrain, TerrainCfg
from legged_fault.envs.terrain_curriculum import TerrainCurriculum


@pytest.fixture(scope="module")
def terrain() -> Terrain:
    return Terrain(TerrainCfg(tile_size=4.0, num_levels=10, num_columns=5, proportions=(1, 1, 1, 1, 1), border=1.0))


def test_initial_levels_columns_and_origins(terrain):
    curriculum = TerrainCurriculum(terrain, num_envs=100, max_init_level=3, seed=1)
    assert curriculum.levels.dtype == torch.long and curriculum.levels.shape == (100,)
    assert curriculum.levels.min() >= 0 and curriculum.levels.max() == 3
    assert torch.equal(torch.bincount(curriculum.column), torch.full((5,), 20))  # envs spread over the columns
    ids = torch.tensor([0, 42, 99])
    expected = torch.tensor(terrain.tile_origin[curriculum.level[ids], curriculum.column[ids]], dtype=torch.float32)
    assert torch.equal(curriculum.origins(ids), expected)
    assert curriculum.origins().shape == (100, 3)
    again = TerrainCurriculum(terrain, num_envs=100, max_init_level=3, seed=1)
    assert torch.equal(again.levels, curriculum.levels)  # seeded
    assert TerrainCurriculum(terrain, num_envs=10).levels.max() == 0  # default: everyone starts on level 0


def test_long_walk_promotes_short_walk_demotes(terrain):
    curriculum = TerrainCurriculum(terrain, num_envs=4)
    curriculum.level[:] = torch.tensor([4, 4, 4, 0])
    ids = torch.arange(4)
    walked = torch.tensor([2.5, 0.5, 1.5, 0.1])  # half a tile is 2 m
    commanded = torch.tensor([10.0, 10.0, 2.0, 10.0])
    curriculum.update(ids, walked, commanded)
    # long walk: up; short of half the command: down; half the command covered: stays; clamped at 0
    assert curriculum.levels.tolist() == [5, 3, 4, 0]
    assert curriculum.mean_level == pytest.approx(3.0)
    before = curriculum.origins(ids[:1])
    curriculum.update(ids[:1], torch.tensor([3.0]), torch.tensor([10.0]))
    assert curriculum.levels.tolist() == [6, 3, 4, 0]  # only the envs being reset move
    assert curriculum.origins(ids[:1])[0, 1] - before[0, 1] == pytest.approx(terrain.tile_size)  # one row up


def test_promotion_past_the_top_gives_a_random_level(terrain):
    curriculum = TerrainCurriculum(terrain, num_envs=200, seed=0)
    curriculum.level[:] = 9
    ids = torch.arange(200)
    curriculum.update(ids, torch.full((200,), 5.0), torch.full((200,), 5.0))
    levels = curriculum.levels
    assert levels.min() >= 0 and levels.max() <= 9
    assert len(levels.unique()) >= 8  # spread over the levels, not stuck at the top


def test_bad_levels(terrain):
    with pytest.raises(ConfigError) as exc:
        TerrainCurriculum(terrain, num_envs=4, max_init_level=10)
    assert "\n" not in str(exc.value) and "allowed: 0-9" in str(exc.value)
    with pytest.raises(ConfigError):
        TerrainCurriculum(terrain, num_envs=0)


def test_its_levels_resume_from_a_checkpoint_of_as_many_envs(terrain):
    curriculum = TerrainCurriculum(terrain, num_envs=2)
    ids = torch.arange(2)
    curriculum.update(ids, torch.tensor([3.0, 3.0]), torch.full((2,), 3.0))  # both walk: one level up
    curriculum.update(ids, torch.tensor([3.0, 0.1]), torch.full((2,), 3.0))  # env 1 falls: back down
    assert curriculum.levels.tolist() == [2, 0]
    restored = TerrainCurriculum(terrain, num_envs=2)
    restored.load_state_dict(curriculum.state_dict())
    assert restored.levels.tolist() == [2, 0]
    # a checkpoint of the retired per-fault levels: its present levels, the kept ones ignored
    restored.load_state_dict({"level": torch.tensor([4, 5]), "kept": torch.tensor([[4, 1], [5, 2]])})
    assert restored.levels.tolist() == [4, 5]
    other = TerrainCurriculum(terrain, num_envs=3)
    other.load_state_dict(curriculum.state_dict())  # of another number of envs: they start afresh
    assert other.levels.tolist() == [0, 0, 0]
