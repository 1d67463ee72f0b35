"""Mesh export (.obj, .ply): MuJoCo's heightfield surface, with flat regions in fewer triangles."""

import numpy as np
import pytest
import torch
import trimesh

from legged_fault.envs.terrain import Terrain, TerrainCfg


def small(preset: str = "curriculum", **kwargs) -> Terrain:
    """Every kind at difficulty 0 and 1 on 2 m tiles (101 x 221 samples)."""
    defaults = dict(tile_size=2.0, platform_size=1.0, num_levels=2, num_columns=5, proportions=(1, 1, 1, 1, 1),
                    border=0.5)
    return Terrain(TerrainCfg(preset=preset, **{**defaults, **kwargs}))


def exported(terrain: Terrain, tmp_path, suffix: str) -> trimesh.Trimesh:
    out = tmp_path / f"terrain{suffix}"
    terrain.export(str(out))
    return trimesh.load(out, process=False, force="mesh")


def check_surface(mesh: trimesh.Trimesh, terrain: Terrain, refine: int) -> None:
    """The mesh is MuJoCo's surface at every point of the sample grid refined `refine` times (the
    samples and, with refine > 1, points inside cells), from every face through the point."""
    grid = (mesh.vertices[:, :2] - terrain.origin) / terrain.horizontal_scale * refine
    corner = np.rint(grid).astype(np.int64)  # (column, row)
    np.testing.assert_allclose(grid, corner, atol=1e-3)  # every vertex is a sample, where MuJoCo has it
    triangle = corner[mesh.faces]
    edge1, edge2 = triangle[:, 1] - triangle[:, 0], triangle[:, 2] - triangle[:, 0]
    assert (edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0] > 0).all()  # none degenerate; normals up
    # Each face against the grid points of its bounding box.
    low = triangle.min(1)
    size = triangle.max(1) - low + 1
    count = size.prod(1)
    face = np.repeat(np.arange(len(triangle)), count)
    k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    point = low[face] + np.stack([k % size[face, 0], k // size[face, 0]], axis=1)
    flat = np.pad(triangle, ((0, 0), (0, 0), (0, 1)))[face].astype(float)  # in the z = 0 plane
    weights = trimesh.triangles.points_to_barycentric(flat, np.pad(point, ((0, 0), (0, 1))).astype(float))
    inside = (weights >= -1e-9).all(1)
    point, face, height = point[inside], face[inside], (weights * mesh.vertices[mesh.faces[face], 2]).sum(1)[inside]
    rows, cols = (np.array(terrain.heights.shape) - 1) * refine + 1
    assert len(np.unique(point[:, 1] * cols + point[:, 0])) == rows * cols  # no gap
    world = terrain.origin + point / refine * terrain.horizontal_scale
    # height_at is MuJoCo's surface (test_terrain.py casts rays); 1e-7 m: float32 precision.
    np.testing.assert_allclose(height, terrain.height_at(torch.from_numpy(world)).numpy(), rtol=0, atol=1e-7)
    sample = (point % refine == 0).all(1)
    np.testing.assert_allclose(height[sample], terrain.heights[point[sample, 1] // refine, point[sample, 0] // refine],
                               rtol=0, atol=1e-7)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_exported_surface_is_mujocos(tmp_path, suffix):
    terrain = small()
    mesh = exported(terrain, tmp_path, suffix)
    check_surface(mesh, terrain, refine=4)  # quarter points tell MuJoCo's cell split from the other diagonal
    rows, cols = terrain.heights.shape
    assert len(mesh.faces) < 2 * (rows - 1) * (cols - 1)  # the border and the platforms are flat


def test_flat_regions_become_rectangles(tmp_path):
    terrain = small("smooth", num_levels=1)  # difficulty 0: no slope, the whole grid at 0
    assert not terrain.heights.any()
    mesh = exported(terrain, tmp_path, ".ply")
    assert len(mesh.faces) == 2 and len(mesh.vertices) == 4
    check_surface(mesh, terrain, refine=1)
    # One raised sample: its four cells keep their triangles, and four rectangles cover the rest.
    bump = small("smooth", num_levels=1)
    bump.heights[20, 50] = 0.1  # before any height_at, which caches the heights
    mesh = exported(bump, tmp_path, ".obj")
    assert len(mesh.faces) == 4 * 2 + 4 * 2
    check_surface(mesh, bump, refine=1)


def test_flat_preset_exports_its_plane(tmp_path):
    mesh = exported(Terrain(TerrainCfg(preset="flat", num_levels=2, num_columns=3)), tmp_path, ".obj")
    assert len(mesh.faces) == 2
    np.testing.assert_allclose(mesh.bounds, [[-25.0, -25.0, 0.0], [3 * 8 + 25.0, 2 * 8 + 25.0, 0.0]])
