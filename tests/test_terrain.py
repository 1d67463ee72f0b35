"""Heightfield terrains: each kind's geometry, MuJoCo agreement, spawning, export and bad input."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest
import torch

from legged_fault.cli import main
from legged_fault.config import ConfigError
from legged_fault.envs.locomotion_env import TaskCfg
from legged_fault.envs.robot import RobotCfg
from legged_fault.envs.scene import build_model
from legged_fault.envs.simulator import ContactCfg
from legged_fault.envs.terrain import PRESETS, Terrain, TerrainCfg, export_terrain
from legged_fault.envs.terrain_kinds import KINDS, KindParams, make_tile, smooth

EVERY_KIND = (1, 1, 1, 1, 1)  # one column per kind over five columns


def small(preset: str = "curriculum", **kwargs) -> Terrain:
    defaults = dict(tile_size=4.0, num_levels=2, num_columns=5, proportions=EVERY_KIND, border=1.0)
    return Terrain(TerrainCfg(preset=preset, **{**defaults, **kwargs}))


@pytest.fixture(scope="module")
def mixed() -> Terrain:
    """Every kind at difficulty 0 and 1, on 4 m tiles."""
    return small()


def outward(tile: np.ndarray) -> np.ndarray:
    """Heights along +x from the tile's centre sample."""
    c = tile.shape[0] // 2
    return tile[c, c:].astype(np.float64)


# ---------------------------------------------------------------- the grid


def test_default_curriculum_grid():
    start = time.perf_counter()
    terrain = Terrain(TerrainCfg())
    assert time.perf_counter() - start < 20  # ~0.3 s here: seconds, not minutes
    assert terrain.heights.shape == (10 * 160 + 2 * 500 + 1, 20 * 160 + 2 * 500 + 1)
    assert terrain.heights.dtype == np.float32
    kinds, counts = np.unique(terrain.tile_kind[0], return_counts=True)
    assert dict(zip(kinds, counts)) == {"smooth": 3, "rough": 3, "discrete": 4, "stairs": 5, "fractal": 5}
    assert (terrain.tile_kind == terrain.tile_kind[0]).all()  # a column is one kind at every level
    np.testing.assert_array_equal(terrain.tile_level[:, 0], np.arange(10))
    np.testing.assert_allclose(terrain.tile_center[0, 0], [4.0, 4.0])
    np.testing.assert_allclose(terrain.tile_center[9, 19], [19.5 * 8, 9.5 * 8])
    # The spawn height is the terrain's height at the tile centre; the border is flat ground.
    centres = torch.tensor(terrain.tile_center, dtype=torch.float64)
    np.testing.assert_allclose(terrain.height_at(centres).numpy(), terrain.tile_origin[..., 2], atol=1e-6)
    assert not terrain.heights[:500].any() and not terrain.heights[:, -500:].any()


def test_proportions_assign_columns_and_accept_a_dict():
    by_tuple = TerrainCfg(num_columns=20, proportions=(0.15, 0.15, 0.2, 0.25, 0.25))
    by_dict = TerrainCfg(num_columns=20, proportions={"stairs": 0.25, "fractal": 0.25, "smooth": 0.15,
                                                      "rough": 0.15, "discrete": 0.2})
    assert by_tuple.proportions == by_dict.proportions
    only_stairs = small(proportions={"stairs": 2.0}, num_levels=1)
    assert set(only_stairs.tile_kind.ravel()) == {"stairs"}


def test_generation_is_seeded():
    a, b, c = small(seed=3), small(seed=3), small(seed=4)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)


# ---------------------------------------------------------------- each kind's geometry


def test_stairs_riser_and_tread():
    terrain = Terrain(TerrainCfg(preset="stairs", num_columns=2, border=0.5))  # 8 m tiles, ten levels
    hs, platform_half = terrain.horizontal_scale, 1.0
    for level in range(10):
        riser = 0.05 + 0.13 * level / 9
        for column, climbs in ((0, True), (1, False)):
            tile = terrain.tile_heights(level, column)
            assert bool(terrain.tile_up[level, column]) is climbs
            profile = outward(tile)
            steps = np.flatnonzero(np.abs(np.diff(profile)) > 1e-4)
            np.testing.assert_allclose(np.diff(profile)[steps], riser if climbs else -riser, atol=1e-5)
            assert steps[0] * hs == pytest.approx(platform_half)  # flat 2 m platform, then the first riser
            np.testing.assert_allclose(np.diff(steps) * hs, 0.30)  # tread width
            assert len(steps) == 10  # 3 m from the platform to the tile edge: ten 0.3 m treads
            assert profile[-1] == pytest.approx(0.0)  # the tile edge meets its neighbour at 0
            # A pyramid: the same flight in every direction, the platform lowest when climbing.
            c = tile.shape[0] // 2
            np.testing.assert_array_equal(tile[c, c::-1][:c], tile[c, c:])
            np.testing.assert_array_equal(tile[c:, c], tile[c, c:])
            centre = terrain.tile_origin[level, column, 2]
            assert centre == pytest.approx(tile.min() if climbs else tile.max())


def test_smooth_slopes_up_and_down():
    terrain = Terrain(TerrainCfg(preset="smooth", num_columns=2, border=0.5))
    hs = terrain.horizontal_scale
    for level in range(10):
        slope = 0.4 * level / 9
        for column, sign in ((0, 1.0), (1, -1.0)):
            tile = terrain.tile_heights(level, column)
            profile = outward(tile)
            np.testing.assert_allclose(profile[:21], profile[0], atol=1e-6)  # the 2 m platform is flat
            np.testing.assert_allclose(np.diff(profile[20:]) / hs, sign * slope, atol=1e-4)
            assert np.abs(tile[0]).max() == pytest.approx(0.0, abs=1e-6)  # zero at the tile edge


def test_rough_is_slope_plus_bounded_noise():
    cfg = TerrainCfg(preset="rough", num_columns=2, tile_size=4.0, border=0.5)
    terrain = Terrain(cfg)
    shape = (cfg.tile_cells, cfg.tile_cells)
    for level in (0, 5, 9):
        for column in (0, 1):
            slope = smooth(np.random.default_rng(0), level / 9, shape, cfg.horizontal_scale, cfg.platform_size,
                           cfg.kinds.smooth, up=bool(terrain.tile_up[level, column]))
            noise = terrain.tile_heights(level, column) - slope
            assert np.abs(noise).max() <= 0.05 + 1e-6
            assert noise.max() > 0.04 and noise.min() < -0.04  # the noise spans its +-0.05 m range
            assert abs(noise.mean()) < 0.01
            np.testing.assert_allclose(outward(noise)[:21], 0.0, atol=1e-6)  # flat platform


def test_discrete_obstacle_heights():
    terrain = Terrain(TerrainCfg(preset="discrete", num_columns=2, border=0.5))
    for level in range(10):
        height = 0.03 + 0.12 * level / 9
        allowed = np.array([0.0, -height, -height / 2, height / 2, height])
        for column in (0, 1):
            tile = terrain.tile_heights(level, column).astype(np.float64)
            nearest = np.abs(tile[..., None] - allowed).min(-1)
            assert nearest.max() < 1e-6  # every sample is ground or an obstacle of the level's height
            assert np.abs(tile).max() == pytest.approx(height, abs=1e-6)
            assert 0.2 < (tile != 0).mean() < 0.98  # rectangles cover part of the tile
            assert not outward(tile)[:21].any()  # flat platform at ground level


def test_fractal_amplitude_per_level():
    terrain = Terrain(TerrainCfg(preset="fractal-levels", num_columns=3, border=0.5))
    for level in range(10):
        amplitude = 0.04 + 0.08 * level / 9
        for column in range(3):
            tile = terrain.tile_heights(level, column)
            assert np.ptp(tile) == pytest.approx(amplitude, rel=0.1)
            assert not outward(tile)[:21].any()  # flat platform
            # Summed octaves: rough at short range, not a single smooth bump.
            assert np.abs(np.diff(tile, axis=1)).max() < 0.2 * amplitude
    evaluation = Terrain(TerrainCfg(preset="fractal", num_levels=10, num_columns=2, border=0.5))
    assert (evaluation.tile_level == 9).all()
    for level in range(10):
        assert np.ptp(evaluation.tile_heights(level, 0)) == pytest.approx(0.12, rel=0.1)


# ---------------------------------------------------------------- MuJoCo


def _ray_heights(model: mujoco.MjModel, points: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geom = np.zeros(1, np.int32)
    down = np.array([0.0, 0.0, -1.0])
    top = 10.0
    return np.array([top - mujoco.mj_ray(model, data, np.array([x, y, top]), down, None, 1, -1, geom)
                     for x, y in points])


def test_height_at_matches_mujoco_ray_casts(mixed):
    assert mixed.heights.min() < -0.1 and mixed.heights.max() > 0.1  # negative heights are mapped too
    spec = mujoco.MjSpec()
    mixed.add_to_spec(spec)
    model = spec.compile()
    rng = np.random.default_rng(0)
    points = []
    for level in range(mixed.num_levels):
        for column in range(mixed.num_columns):
            points.append(mixed.tile_center[level, column] + rng.uniform(-2.0, 2.0, (300, 2)))
    points = np.concatenate(points)
    expected = _ray_heights(model, points)
    for dtype in (torch.float64, torch.float32):
        got = mixed.height_at(torch.tensor(points, dtype=dtype))
        assert got.dtype == dtype and got.shape == (len(points),)
        np.testing.assert_allclose(got.double().numpy(), expected, atol=1e-3)
    # The batch shape is kept: (N, P, 2) -> (N, P).
    assert mixed.height_at(torch.tensor(points, dtype=torch.float32).view(10, -1, 2)).shape == (10, 300)


def test_sample_at_reads_the_nearest_vertex_of_the_surface(mixed):
    rng = np.random.default_rng(1)
    rows, cols = mixed.heights.shape
    h = mixed.horizontal_scale
    # random points, some outside the grid: the nearest sample of the clamped grid position
    x = rng.uniform(mixed.origin[0] - 1.0, mixed.origin[0] + cols * h + 1.0, 2000)
    y = rng.uniform(mixed.origin[1] - 1.0, mixed.origin[1] + rows * h + 1.0, 2000)
    c = np.clip(np.round((x - mixed.origin[0]) / h), 0, cols - 1).astype(int)
    r = np.clip(np.round((y - mixed.origin[1]) / h), 0, rows - 1).astype(int)
    got = mixed.sample_at_xy(torch.tensor(x, dtype=torch.float32), torch.tensor(y, dtype=torch.float32))
    np.testing.assert_allclose(got.numpy(), mixed.heights[r, c], atol=1e-6)
    # at the vertices themselves the sample is the exact surface height
    vx = torch.tensor(mixed.origin[0] + c * h, dtype=torch.float64)
    vy = torch.tensor(mixed.origin[1] + r * h, dtype=torch.float64)
    np.testing.assert_allclose(mixed.sample_at_xy(vx, vy).numpy(), mixed.height_at_xy(vx, vy).numpy(), atol=1e-9)
    assert mixed.sample_at_xy(vx.view(40, 50), vy.view(40, 50)).shape == (40, 50)


def test_height_at_clamps_outside_the_grid(mixed):
    rows, cols = mixed.heights.shape
    far = torch.tensor([[-50.0, -50.0], [1e3, 1e3], [-50.0, mixed.tile_center[1, 3, 1]]], dtype=torch.float64)
    got = mixed.height_at(far).numpy()
    row = int(round((mixed.tile_center[1, 3, 1] - mixed.origin[1]) / mixed.horizontal_scale))
    np.testing.assert_allclose(got, [mixed.heights[0, 0], mixed.heights[-1, -1], mixed.heights[row, 0]], atol=1e-6)


def test_terrain_geom_in_the_model(mixed):
    model = build_model(RobotCfg(), ContactCfg(), mixed)
    geom = model.geom("terrain")
    assert geom.type[0] == mujoco.mjtGeom.mjGEOM_HFIELD
    assert (geom.contype[0], geom.conaffinity[0], geom.group[0]) == (0, 1, 0)
    assert model.nhfield == 1 and (model.hfield_nrow[0], model.hfield_ncol[0]) == mixed.heights.shape


def test_go1_rests_on_every_difficulty_zero_platform():
    terrain = small(num_levels=1)
    assert set(terrain.tile_kind[0]) == set(KINDS)
    robot = RobotCfg()
    model = build_model(robot, ContactCfg(), terrain)
    data = mujoco.MjData(model)
    for column in range(terrain.num_columns):
        x, y, ground = terrain.tile_origin[0, column]
        mujoco.mj_resetData(model, data)
        data.qpos[:3] = [x, y, ground + robot.spawn_height]
        data.qpos[7:] = robot.default_joint_pos
        data.ctrl[:] = robot.default_joint_pos  # the position servos hold the stance
        for _ in range(300):  # 1.5 s
            mujoco.mj_step(model, data)
        kind = terrain.tile_kind[0, column]
        assert 0.27 < data.qpos[2] - ground < 0.31, kind
        assert np.linalg.norm(data.qpos[:2] - [x, y]) < 0.05, kind
        assert np.abs(data.qvel[:3]).max() < 0.05, kind  # at rest


def test_the_default_border_outlasts_an_episode_walked_straight_off_an_edge_tile():
    task = TaskCfg()
    fastest = np.hypot(task.commands.lin_vel_x[1], task.commands.lin_vel_y[1])  # m/s
    reach = task.terrain.tile_size / 2 + task.terrain.border  # from an edge tile's centre to the heightfield's end
    assert reach >= fastest * task.episode_length  # walking off it is falling off the world


def test_flat_preset_is_a_plane():
    terrain = Terrain(TerrainCfg(preset="flat", num_levels=2, num_columns=3))
    assert terrain.is_flat
    model = build_model(RobotCfg(), ContactCfg(), terrain)
    assert model.geom("terrain").type[0] == mujoco.mjtGeom.mjGEOM_PLANE and model.nhfield == 0
    xy = torch.randn(4, 7, 2) * 30
    assert torch.equal(terrain.height_at(xy), torch.zeros(4, 7))
    assert (terrain.tile_origin[..., 2] == 0).all() and terrain.tile_origin.shape == (2, 3, 3)
    mesh = terrain.to_trimesh()
    np.testing.assert_allclose(mesh.bounds[:, :2], [[-25.0, -25.0], [3 * 8 + 25.0, 2 * 8 + 25.0]])


# ---------------------------------------------------------------- mesh and export


def test_mesh_matches_the_heightfield(mixed):
    mesh = mixed.to_trimesh()
    rows, cols = mixed.heights.shape
    assert len(mesh.vertices) == rows * cols and len(mesh.faces) == 2 * (rows - 1) * (cols - 1)
    np.testing.assert_allclose(mesh.vertices[:, 2], mixed.heights.ravel())
    np.testing.assert_allclose(mesh.vertices[cols + 1, :2], mixed.origin + mixed.horizontal_scale)
    assert (mesh.face_normals[:, 2] > 0).all()
    # MuJoCo's split: every triangle holds its cell's (r, c) and (r+1, c+1) corners.
    assert (mesh.faces.max(1) - mesh.faces.min(1) == cols + 1).all()


def test_mesh_of_a_region_and_with_a_stride(mixed):
    """Viewers get only the part around the robots, and coarser: the samples kept are the grid's own."""
    x0, y0 = mixed.origin + 40 * mixed.horizontal_scale
    region = (x0, y0, x0 + 1.0, y0 + 0.5)
    mesh = mixed.to_trimesh(region)
    assert len(mesh.vertices) == 21 * 11 and len(mesh.faces) == 2 * 20 * 10
    np.testing.assert_allclose(mesh.bounds[:, :2], [[x0, y0], [x0 + 1.0, y0 + 0.5]], atol=1e-9)
    np.testing.assert_allclose(mesh.vertices[:, 2], mixed.heights[40:51, 40:61].ravel())
    coarse = mixed.to_trimesh(region, stride=5)
    assert len(coarse.vertices) == 5 * 3
    np.testing.assert_allclose(coarse.vertices[:, 2], mixed.heights[40:51:5, 40:61:5].ravel())
    flat = Terrain(TerrainCfg(preset="flat", num_levels=2, num_columns=3)).to_trimesh((-100.0, 1.0, 2.0, 3.0))
    np.testing.assert_allclose(flat.bounds[:, :2], [[-25.0, 1.0], [2.0, 3.0]])  # clipped to the grid


def test_npz_export_layout(mixed, tmp_path):
    out = tmp_path / "terrain.npz"
    mixed.export(str(out))
    with np.load(out) as npz:
        assert set(npz.files) == {"heights", "horizontal_scale", "tile_size", "origin", "tile_kind", "tile_level",
                                  "tile_center"}
        heights, hs, origin = npz["heights"], float(npz["horizontal_scale"]), npz["origin"]
        assert float(npz["tile_size"]) == 4.0 and npz["tile_kind"].shape == (2, 5)
        np.testing.assert_array_equal(npz["tile_kind"], mixed.tile_kind)
        np.testing.assert_array_equal(npz["tile_level"], mixed.tile_level)
        np.testing.assert_allclose(npz["tile_center"], mixed.tile_center)
    # heights[r, c] is the surface at origin + (c, r) * horizontal_scale.
    r, c = np.random.default_rng(0).integers(0, heights.shape, (500, 2)).T
    world = origin + np.stack([c, r], axis=1) * hs
    np.testing.assert_allclose(mixed.height_at(torch.tensor(world)).numpy(), heights[r, c], atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["terrain.npz"]  # no temporary file left behind


def test_cli_writes_a_terrain(tmp_path, capsys):
    out = tmp_path / "flat.npz"
    assert main(["terrain", "--preset", "flat", "--seed", "1", "--out", str(out)]) == 0
    with np.load(out) as npz:
        assert not npz["heights"].any() and npz["tile_kind"].shape == (10, 20)
    assert main(["terrain", "--preset", "flat", "--out", str(tmp_path / "x.stl")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and ".obj, .ply, .npz" in err


# ---------------------------------------------------------------- bad input


def _one_line(excinfo: pytest.ExceptionInfo, *needles: str) -> None:
    message = str(excinfo.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message


def test_unknown_preset():
    with pytest.raises(ConfigError) as exc:
        TerrainCfg(preset="mountains")
    _one_line(exc, "'mountains'", ", ".join(PRESETS))


def test_unknown_kind():
    with pytest.raises(ConfigError) as exc:
        TerrainCfg(proportions={"stairs": 1.0, "lava": 1.0})
    _one_line(exc, "'lava'", ", ".join(KINDS))
    with pytest.raises(ConfigError) as exc:
        make_tile("lava", np.random.default_rng(0), 0.5, (10, 10), 0.05, 0.2, KindParams())
    _one_line(exc, "'lava'", ", ".join(KINDS))


@pytest.mark.parametrize("proportions", [(0, 0, 0, 0, 0), (1, -1, 0, 0, 0), (1, 1), {"stairs": 0.0}])
def test_bad_proportions(proportions):
    with pytest.raises(ConfigError) as exc:
        TerrainCfg(proportions=proportions)
    _one_line(exc, "positive sum", ", ".join(KINDS))


def test_level_out_of_range(mixed):
    with pytest.raises(ConfigError) as exc:
        mixed.tile_heights(2, 0)
    _one_line(exc, "level 2", "allowed: 0-1")
    with pytest.raises(ConfigError) as exc:
        Terrain(TerrainCfg(preset="flat")).tile_heights(-1, 0)
    _one_line(exc, "allowed: 0-9")


def test_bad_sizes_and_extension(tmp_path):
    with pytest.raises(ConfigError) as exc:
        TerrainCfg(tile_size=8.03)
    _one_line(exc, "whole multiple")
    with pytest.raises(ConfigError) as exc:
        TerrainCfg(platform_size=9.0)
    _one_line(exc, "platform_size")
    with pytest.raises(ConfigError) as exc:
        export_terrain("flat", 0, str(tmp_path / "terrain.stl"))
    _one_line(exc, ".obj, .ply, .npz")
    with pytest.raises(ConfigError) as exc:
        export_terrain("mountains", 0, str(tmp_path / "terrain.npz"))
    _one_line(exc, ", ".join(PRESETS))
