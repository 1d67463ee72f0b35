"""The terrain: one MuJoCo heightfield holding a grid of tiles (rows: difficulty levels, columns: kinds).

Layout (MuJoCo's, row along y): `heights[r, c]` is the height at world `origin + (c, r) * horizontal_scale`.
Tile (level l, column k) covers samples `border + l * n ...` in rows and `border + k * n ...` in columns,
n = tile_size / horizontal_scale; its spawn platform sits at its centre sample. A flat border surrounds the
grid, and the tile grid starts at world (0, 0). See terrain_kinds.py for the geometry of each kind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import BinaryIO

import mujoco
import numpy as np
import torch
import trimesh

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_choice, check_out_path, check_positive, named_weights
from legged_fault.envs.terrain_kinds import DIRECTIONAL, KINDS, KindParams, cells, check_kind, make_tile

PRESETS = ("flat", "curriculum", "fractal", "smooth", "rough", "discrete", "stairs", "fractal-levels")
# A preset naming one kind: every column is that kind, at every level.
_SINGLE_KIND = {"smooth": "smooth", "rough": "rough", "discrete": "discrete", "stairs": "stairs",
                "fractal-levels": "fractal", "fractal": "fractal"}
EXPORT_FORMATS = (".obj", ".ply", ".npz")
BASE_DEPTH = 1.0  # m of solid box MuJoCo puts below the heightfield's lowest point


@dataclass
class TerrainCfg:
    preset: str = "curriculum"
    tile_size: float = 8.0  # m, square tiles
    horizontal_scale: float = 0.05  # m between height samples: at 0.1 m a stair riser becomes a ramp
    num_levels: int = 10  # rows; level l has difficulty l / (num_levels - 1)
    num_columns: int = 20
    # Column share of each kind, in the order smooth, rough, discrete, stairs, fractal (or a dict by name).
    proportions: tuple[float, ...] | dict[str, float] = (0.15, 0.15, 0.2, 0.25, 0.25)
    # m of flat ground around the grid (legged_gym's 25): an episode at 1 m/s covers 20 m, and a robot
    # that walks off the heightfield falls off the world (at 5 m, a quarter of the trained policy's falls)
    border: float = 25.0
    platform_size: float = 2.0  # m, the flat square at each tile's centre where robots spawn
    seed: int = 0
    kinds: KindParams = field(default_factory=KindParams)

    def __post_init__(self) -> None:
        check_choice("terrain preset", self.preset, PRESETS)
        for name in ("tile_size", "horizontal_scale", "platform_size"):
            check_positive(f"terrain.{name}", getattr(self, name))
        for name in ("num_levels", "num_columns"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ConfigError(f"terrain.{name} must be a whole number >= 1, got {getattr(self, name)}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"terrain.seed must be a whole number >= 0, got {self.seed}")
        if self.border < 0:
            raise ConfigError(f"terrain.border must be >= 0 m, got {self.border}")
        n = self.tile_size / self.horizontal_scale
        if abs(n - round(n)) > 1e-6 * n:
            raise ConfigError(f"terrain.tile_size {self.tile_size} must be a whole multiple of "
                              f"terrain.horizontal_scale {self.horizontal_scale}")
        if self.platform_size >= self.tile_size:
            raise ConfigError(f"terrain.platform_size {self.platform_size} must be < "
                              f"terrain.tile_size {self.tile_size}")
        self.proportions = named_weights("terrain.proportions", self.proportions, KINDS, "kind", check_kind)

    @property
    def tile_cells(self) -> int:
        return cells(self.tile_size, self.horizontal_scale)

    @property
    def border_cells(self) -> int:
        return int(round(self.border / self.horizontal_scale))


def column_kinds(proportions: tuple[float, ...], num_columns: int) -> list[str]:
    """Kinds by cumulative proportion, as legged_gym assigns them: column k takes the kind whose
    cumulative share first passes the column's midpoint (k + 0.5) / num_columns."""
    bounds = np.cumsum(proportions) / sum(proportions)
    picks = np.searchsorted(bounds, (np.arange(num_columns) + 0.5) / num_columns, side="right")
    return [KINDS[min(i, len(KINDS) - 1)] for i in picks]


def _layout(cfg: TerrainCfg) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per tile (levels, columns): kind name, level, difficulty in [0, 1], and up (see terrain_kinds)."""
    levels, columns = cfg.num_levels, cfg.num_columns
    if cfg.preset == "flat":
        kinds = ["flat"] * columns
    elif cfg.preset == "curriculum":
        kinds = column_kinds(cfg.proportions, columns)
    else:
        kinds = [_SINGLE_KIND[cfg.preset]] * columns
    tile_kind = np.array([kinds] * levels)
    tile_level = np.repeat(np.arange(levels)[:, None], columns, axis=1)
    if cfg.preset == "fractal":  # the paper's evaluation terrain: the top amplitude everywhere
        tile_level[:] = levels - 1
        difficulty = np.ones(tile_level.shape)
    else:
        difficulty = tile_level / max(levels - 1, 1)
    # Directional kinds alternate up/down over their columns, so each direction gets half of them.
    ordinal = np.array([kinds[:k].count(kinds[k]) for k in range(columns)])
    up = np.array([kind in DIRECTIONAL for kind in kinds]) & (ordinal % 2 == 0)
    return tile_kind, tile_level, difficulty, np.repeat(up[None, :], levels, axis=0)


class Terrain:
    """The generated terrain: heights, tile metadata, MuJoCo geometry and height sampling."""

    def __init__(self, cfg: TerrainCfg | None = None) -> None:
        self.cfg = cfg = cfg if cfg is not None else TerrainCfg()
        self.is_flat = cfg.preset == "flat"
        self.tile_kind, self.tile_level, self.tile_difficulty, self.tile_up = _layout(cfg)
        self.horizontal_scale = cfg.horizontal_scale
        self.tile_size = cfg.tile_size
        n, b = cfg.tile_cells, cfg.border_cells
        self.origin = np.array([-b * self.horizontal_scale] * 2)
        levels, columns = self.tile_kind.shape
        # Sample index of each tile's centre: (row, col) = (b + l n + n // 2, b + k n + n // 2).
        centre_row = b + np.arange(levels) * n + n // 2
        centre_col = b + np.arange(columns) * n + n // 2
        centre = np.stack(np.broadcast_arrays(centre_col[None, :], centre_row[:, None]), axis=-1)
        self.tile_center = self.origin + centre * self.horizontal_scale  # (levels, columns, 2) world x, y
        if self.is_flat:  # MuJoCo gets a plane; a zero grid clamps to 0 everywhere
            self.heights = np.zeros((2, 2), np.float32)
            platform = np.zeros((levels, columns))
        else:
            self.heights = self._generate()
            platform = self.heights[np.ix_(centre_row, centre_col)]
        self.tile_origin = np.concatenate([self.tile_center, platform[..., None]], axis=-1)
        self._samplers: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}

    def _generate(self) -> np.ndarray:
        cfg = self.cfg
        n, b = cfg.tile_cells, cfg.border_cells
        levels, columns = self.tile_kind.shape
        # One extra sample row and column: the grid then ends on a border sample, symmetric with its start.
        heights = np.zeros((levels * n + 2 * b + 1, columns * n + 2 * b + 1), np.float32)
        for level in range(levels):
            for column in range(columns):
                rng = np.random.default_rng([cfg.seed, level, column])  # a tile does not depend on its neighbours
                tile = make_tile(str(self.tile_kind[level, column]), rng, float(self.tile_difficulty[level, column]),
                                 (n, n), cfg.horizontal_scale, cfg.platform_size, cfg.kinds,
                                 up=bool(self.tile_up[level, column]))
                heights[b + level * n:b + (level + 1) * n, b + column * n:b + (column + 1) * n] = tile
        return heights

    @property
    def num_levels(self) -> int:
        return self.tile_kind.shape[0]

    @property
    def num_columns(self) -> int:
        return self.tile_kind.shape[1]

    def tile_heights(self, level: int, column: int) -> np.ndarray:
        """The (n, n) height samples of one tile (a view; zeros on the flat preset)."""
        check_level(level, self.num_levels)
        if not 0 <= column < self.num_columns:
            raise ConfigError(f"terrain column {column} is out of range; allowed: 0-{self.num_columns - 1}")
        n, b = self.cfg.tile_cells, self.cfg.border_cells
        if self.is_flat:
            return np.zeros((n, n), np.float32)
        return self.heights[b + level * n:b + (level + 1) * n, b + column * n:b + (column + 1) * n]

    # ---------------------------------------------------------------- MuJoCo

    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        """Add the one geom named "terrain" (a plane, or the heightfield) to the spec's worldbody."""
        common = dict(name="terrain", contype=0, conaffinity=1, group=0)
        if self.is_flat:
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], **common)
            return
        rows, cols = self.heights.shape
        low, high = float(self.heights.min()), float(self.heights.max())
        half_x, half_y = (cols - 1) * self.horizontal_scale / 2, (rows - 1) * self.horizontal_scale / 2
        # MuJoCo rescales the data to [0, 1] and multiplies by size[2]: with size[2] = max - min and the
        # geom lowered to min, the surface is `heights` again (negative heights included). A constant
        # grid becomes zeros, so any size[2] > 0 then works.
        spec.add_hfield(name="terrain", nrow=rows, ncol=cols, userdata=self.heights.ravel(),
                        size=[half_x, half_y, high - low if high > low else 1.0, BASE_DEPTH])
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                                pos=[self.origin[0] + half_x, self.origin[1] + half_y, low], **common)

    # ---------------------------------------------------------------- height sampling

    def _samples_on(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        """The height samples, flattened row by row, on the caller's device and dtype (made once each)."""
        key = (device, dtype)
        if key not in self._samplers:
            self._samplers[key] = torch.as_tensor(self.heights.ravel(), dtype=dtype, device=device)
        return self._samplers[key]

    def _grid_coords(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World x, y -> fractional column and row, clamped to the grid (new contiguous tensors)."""
        rows, cols = self.heights.shape
        inv = 1.0 / self.horizontal_scale
        u = torch.add(-self.origin[0] * inv, x, alpha=inv).clamp_(0, cols - 1)
        v = torch.add(-self.origin[1] * inv, y, alpha=inv).clamp_(0, rows - 1)
        if v.dtype == torch.float32 and rows * cols >= 2**24:  # float32 counts cells exactly only up to 2^24
            u, v = u.double(), v.double()
        return u, v

    def height_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Terrain height (...) at world points xy (..., 2), as MuJoCo's heightfield surface has it.

        Points outside the grid take the height of the nearest edge sample.
        """
        return self.height_at_xy(xy[..., 0], xy[..., 1])

    def height_at_xy(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """height_at with the coordinates apart: (...) heights at world points (x, y), each (...)."""
        if self.is_flat:
            return x.new_zeros(x.shape)
        flat = self._samples_on(x.device, x.dtype)
        pairs = flat.as_strided((flat.numel() - 1, 2), (1, 1))  # (sample, next sample): one gather, two corners
        cols = self.heights.shape[1]
        u, v = self._grid_coords(x.reshape(-1), y.reshape(-1))
        c0, r0 = u.floor().clamp_(max=cols - 2), v.floor().clamp_(max=self.heights.shape[0] - 2)
        fx, fy = u.sub_(c0).to(x.dtype), v.sub_(r0).to(x.dtype)
        cell = torch.addcmul(c0, r0, r0.new_tensor(float(cols))).long()  # float arithmetic: int64 is slower here
        (h00, h01), (h10, h11) = pairs.index_select(0, cell).unbind(1), pairs.index_select(0, cell + cols).unbind(1)
        # MuJoCo splits every cell along its (r, c)-(r+1, c+1) diagonal (engine_ray.c and the heightfield
        # collider alike): below it (fx >= fy) h = h00 + fx (h01 - h00) + fy (h11 - h01), above it
        # h = h00 + fy (h10 - h00) + fx (h11 - h10); both are h00 + fx (h01 - h00) + fy (h10 - h00)
        # + min(fx, fy) (h11 - h01 - h10 + h00). Arithmetic only: torch.where is ~20x slower on the CPU.
        height = torch.addcmul(h00, fx, h01 - h00).addcmul_(fy, h10 - h00)
        return height.addcmul_(torch.minimum(fx, fy), h11 - h01 - h10 + h00).view(x.shape)

    def sample_at_xy(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The height sample (a vertex of MuJoCo's surface) nearest each world point (x, y), (...).

        What a height scan reads, as legged_gym's scan reads its grid samples: one gather per point,
        several times cheaper than height_at's exact surface (points outside the grid: the nearest edge)."""
        if self.is_flat:
            return x.new_zeros(x.shape)
        u, v = self._grid_coords(x, y)
        index = torch.addcmul(u.round_(), v.round_(), v.new_tensor(float(self.heights.shape[1]))).int()
        return self._samples_on(x.device, x.dtype).index_select(0, index.view(-1)).view(x.shape)

    # ---------------------------------------------------------------- export

    def to_trimesh(self, region: tuple[float, float, float, float] | None = None, stride: int = 1) -> trimesh.Trimesh:
        """The surface as a triangle mesh, split per cell as MuJoCo splits it (a 2-triangle rectangle
        over the grid and border for the flat preset). `region` (x0, y0, x1, y1), world metres, keeps
        only that part of the grid, and `stride` > 1 every stride-th sample: a smaller mesh for viewers
        (with a stride it no longer matches MuJoCo's triangles exactly)."""
        if self.is_flat:  # the plane under the grid and its border
            n, b = self.cfg.tile_cells, self.cfg.border_cells
            extent = (np.array([self.num_columns, self.num_levels]) * n + 2 * b) * self.horizontal_scale
            x0, y0 = self.origin
            x1, y1 = self.origin + extent
            if region is not None:
                x0, y0, x1, y1 = max(x0, region[0]), max(y0, region[1]), min(x1, region[2]), min(y1, region[3])
            vertices = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=float)
            return trimesh.Trimesh(vertices, np.array([[0, 1, 2], [0, 2, 3]]), process=False)
        rows, cols = self.heights.shape
        r_idx, c_idx = np.arange(rows), np.arange(cols)
        if region is not None:
            lo = np.floor((np.asarray(region[:2]) - self.origin) / self.horizontal_scale).astype(int)
            hi = np.ceil((np.asarray(region[2:]) - self.origin) / self.horizontal_scale).astype(int)
            c_idx = np.arange(np.clip(lo[0], 0, cols - 2), np.clip(hi[0], 1, cols - 1) + 1)
            r_idx = np.arange(np.clip(lo[1], 0, rows - 2), np.clip(hi[1], 1, rows - 1) + 1)
        r_idx, c_idx = r_idx[::stride], c_idx[::stride]
        heights = self.heights[np.ix_(r_idx, c_idx)]
        x = self.origin[0] + c_idx * self.horizontal_scale
        y = self.origin[1] + r_idx * self.horizontal_scale
        gx, gy = np.meshgrid(x, y)
        vertices = np.stack([gx.ravel(), gy.ravel(), heights.ravel()], axis=1)
        index = np.arange(heights.size).reshape(heights.shape)
        faces = _triangles(index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1])
        return trimesh.Trimesh(vertices, faces, process=False)

    def surface_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole surface as float32 vertices (n, 3) and int32 faces (m, 3), for export: MuJoCo's
        triangles, except that each rectangle of flat cells (all its samples at one height) is two
        triangles. The surface stays the same everywhere; samples inside such a rectangle are no vertex,
        and the rectangle's neighbours meet its edges in T-junctions."""
        if self.is_flat:
            mesh = self.to_trimesh()
            return mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32)
        heights = self.heights
        faces = _merged_faces(heights)
        used = np.zeros(heights.size, bool)
        used[faces] = True
        faces = (np.cumsum(used, dtype=np.int32) - 1)[faces]  # renumbered over the used samples
        used = used.reshape(heights.shape)
        x = (self.origin[0] + np.arange(heights.shape[1]) * self.horizontal_scale).astype(np.float32)
        y = (self.origin[1] + np.arange(heights.shape[0]) * self.horizontal_scale).astype(np.float32)
        vertices = np.stack([np.broadcast_to(x, heights.shape)[used], np.broadcast_to(y[:, None], heights.shape)[used],
                             heights[used]], axis=1)
        return vertices, faces

    def export(self, out: str) -> None:
        """Write the mesh (.obj, .ply) or the heights and tile metadata (.npz), atomically."""
        path = check_out_path("terrain output", out, EXPORT_FORMATS)
        if path.suffix.lower() == ".npz":
            arrays = dict(heights=self.heights, horizontal_scale=np.float64(self.horizontal_scale),
                          tile_size=np.float64(self.tile_size), origin=self.origin, tile_kind=self.tile_kind,
                          tile_level=self.tile_level, tile_center=self.tile_center)
            write_atomic(path, lambda f: np.savez(f, **arrays))
        else:
            vertices, faces = self.surface_mesh()
            write = _write_obj if path.suffix.lower() == ".obj" else _write_ply
            write_atomic(path, lambda f: write(f, vertices, faces))


def _merged_faces(heights: np.ndarray) -> np.ndarray:
    """surface_mesh's int32 triangles, over the samples of `heights` (row-major indices)."""
    rows, cols = heights.shape
    corner = heights[:-1, :-1]
    flat = (corner == heights[:-1, 1:]) & (corner == heights[1:, :-1]) & (corner == heights[1:, 1:])
    # Runs of flat cells along each row (neighbouring flat cells share an edge, hence their height),
    # then runs over the same columns on consecutive rows stacked into one rectangle.
    edges = np.diff(np.pad(flat, ((0, 0), (1, 1))).view(np.int8), axis=1)
    run_row, run_c0 = np.nonzero(edges == 1)
    run_c1 = np.nonzero(edges == -1)[1]  # one past the run's last cell
    order = np.lexsort((run_row, run_c1, run_c0))
    run_row, run_c0, run_c1 = run_row[order], run_c0[order], run_c1[order]
    first = np.ones(len(order), bool)
    first[1:] = (run_c0[1:] != run_c0[:-1]) | (run_c1[1:] != run_c1[:-1]) | (run_row[1:] != run_row[:-1] + 1)
    # A rectangle's first and last sample rows (as offsets); its last run is the one before the next's first.
    bottom, top = run_row[first] * cols, (run_row[np.roll(first, -1)] + 1) * cols
    left, right = run_c0[first], run_c1[first]
    cell = np.flatnonzero(~flat)
    a = (cell + cell // (cols - 1)).astype(np.int32)  # the sample at each other cell's (r, c) corner
    rectangles = _triangles(bottom + left, bottom + right, top + right, top + left).astype(np.int32)
    return np.concatenate([rectangles, _triangles(a, a + 1, a + cols + 1, a + cols)])


def _triangles(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Quads' corners (r, c) (r, c+1) (r+1, c+1) (r+1, c) -> their triangles, split along the (r, c)-(r+1, c+1)
    diagonal as MuJoCo splits its cells; counter-clockwise from above: normals up."""
    faces = np.empty((2, a.size, 3), a.dtype)  # filled in place: stacking copies the default grid's twice
    faces[:, :, 0] = a.ravel()
    faces[0, :, 1], faces[0, :, 2] = b.ravel(), c.ravel()
    faces[1, :, 1], faces[1, :, 2] = c.ravel(), d.ravel()
    return faces.reshape(-1, 3)


_CHUNK = 1 << 18  # rows written at a time: bounds the writers' temporary arrays


def _write_ply(f: BinaryIO, vertices: np.ndarray, faces: np.ndarray) -> None:
    f.write(("ply\nformat binary_little_endian 1.0\n"
             f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
             f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n").encode())
    f.write(vertices.astype("<f4", copy=False))
    record = np.dtype([("count", "u1"), ("index", "<i4", (3,))])
    for start in range(0, len(faces), _CHUNK):
        part = faces[start:start + _CHUNK]
        out = np.empty(len(part), record)
        out["count"], out["index"] = 3, part
        f.write(out)


def _write_obj(f: BinaryIO, vertices: np.ndarray, faces: np.ndarray) -> None:
    for start in range(0, len(vertices), _CHUNK):
        f.write(_lines(b"v", _decimal(vertices[start:start + _CHUNK])))
    numbers = np.arange(1, len(vertices) + 1).astype(f"S{len(str(len(vertices)))}")  # OBJ counts from 1
    for start in range(0, len(faces), _CHUNK):
        f.write(_lines(b"f", numbers[faces[start:start + _CHUNK]]))


def _decimal(values: np.ndarray) -> np.ndarray:
    """numpy's shortest round-trip text of each value, as bytes strings. Formatting is the slow part: each
    distinct value is formatted once (a grid has few distinct x and y)."""
    distinct, index = np.unique(values, return_inverse=True)
    text = distinct.astype("S")
    return text.astype(f"S{np.char.str_len(text).max()}")[index].reshape(values.shape)  # numpy picks 32 bytes


def _lines(keyword: bytes, fields: np.ndarray) -> np.ndarray:
    """The bytes of lines `keyword field field ...` from an (n, m) array of numpy bytes strings."""
    n, m = fields.shape
    width = fields.dtype.itemsize
    out = np.zeros((n, len(keyword) + m * (width + 1) + 1), np.uint8)
    out[:, :len(keyword)] = np.frombuffer(keyword, np.uint8)
    cells = out[:, len(keyword):-1].reshape(n, m, width + 1)
    cells[..., 0] = ord(" ")
    cells[..., 1:] = fields.view(np.uint8).reshape(n, m, width)
    out[:, -1] = ord("\n")
    return out[out != 0]  # numpy pads shorter strings with NULs


def check_level(level: int, num_levels: int) -> None:
    if not 0 <= level < num_levels:
        raise ConfigError(f"terrain level {level} is out of range; allowed: 0-{num_levels - 1}")


def export_terrain(preset: str, seed: int, out: str) -> None:
    """`legged-fault terrain`: generate a preset with the default sizes and write it to `out`."""
    check_out_path("terrain output", out, EXPORT_FORMATS)  # before generating: a bad name fails at once
    Terrain(TerrainCfg(preset=preset, seed=seed)).export(out)


__all__ = ["EXPORT_FORMATS", "PRESETS", "Terrain", "TerrainCfg", "check_level", "column_kinds", "export_terrain"]
