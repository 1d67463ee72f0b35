"""One pure function per terrain kind: the heights (m) of one tile, Go1-sized (docs/terrain.md).

Every kind takes `(rng, difficulty, shape, horizontal_scale, platform_size, params)` and returns
a float64 (rows, cols) array of heights. Sample (i, j) of a tile lies (i - rows // 2, j - cols // 2)
cells from the tile's centre sample, where a flat spawn platform `platform_size` metres wide sits.
Directional kinds (smooth, rough, stairs) also take `up`: True puts the platform at the bottom,
so a robot leaving it climbs; False puts it on top, so it descends. Slopes and stairs reach
height 0 at the tile's edge, so neighbouring tiles meet without a cliff.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from legged_fault.config import ConfigError, check_positive, check_range

KINDS = ("smooth", "rough", "discrete", "stairs", "fractal")
DIRECTIONAL = ("smooth", "rough", "stairs")


@dataclass
class SlopeParams:
    max_slope: float = 0.4  # rise per metre at difficulty 1 (~22 degrees)

    def __post_init__(self) -> None:
        if self.max_slope < 0:
            raise ConfigError(f"terrain.kinds.smooth.max_slope must be >= 0, got {self.max_slope}")


@dataclass
class RoughParams:
    max_slope: float = 0.4
    noise: float = 0.05  # uniform noise in +-noise metres, at every difficulty
    # Noise is drawn this far apart (m) and interpolated: independent noise per 5 cm cell is a bed of spikes.
    noise_step: float = 0.2
    blend: float = 0.3  # m over which the noise fades out at the platform and the tile edge

    def __post_init__(self) -> None:
        for name in ("max_slope", "noise"):
            if getattr(self, name) < 0:
                raise ConfigError(f"terrain.kinds.rough.{name} must be >= 0, got {getattr(self, name)}")
        check_positive("terrain.kinds.rough.noise_step", self.noise_step)
        check_positive("terrain.kinds.rough.blend", self.blend)


@dataclass
class DiscreteParams:
    min_height: float = 0.03  # obstacle height at difficulty 0 ...
    height_gain: float = 0.12  # ... plus this times the difficulty
    size: tuple[float, float] = (1.0, 2.0)  # side lengths of the rectangles (m)
    count: int = 20

    def __post_init__(self) -> None:
        check_range("terrain.kinds.discrete.size", self.size)
        check_positive("terrain.kinds.discrete.size", self.size[0])
        check_positive("terrain.kinds.discrete.count", self.count)
        if self.min_height < 0 or self.height_gain < 0:
            raise ConfigError("terrain.kinds.discrete.min_height and height_gain must be >= 0")


@dataclass
class StairsParams:
    min_riser: float = 0.05  # riser at difficulty 0 ...
    riser_gain: float = 0.13  # ... plus this times the difficulty (0.18 m at the top)
    tread: float = 0.30

    def __post_init__(self) -> None:
        check_positive("terrain.kinds.stairs.tread", self.tread)
        if self.min_riser < 0 or self.riser_gain < 0:
            raise ConfigError("terrain.kinds.stairs.min_riser and riser_gain must be >= 0")


@dataclass
class FractalParams:
    amplitude: tuple[float, float] = (0.04, 0.12)  # a tile's peak-to-peak height at difficulty 0 and 1
    octaves: int = 4
    lacunarity: float = 2.0  # frequency ratio of successive octaves
    gain: float = 0.4  # amplitude ratio of successive octaves
    wavelength: float = 2.0  # m, of the first octave
    blend: float = 0.5  # m over which the noise fades out at the platform and the tile edge

    def __post_init__(self) -> None:
        check_range("terrain.kinds.fractal.amplitude", self.amplitude)
        check_positive("terrain.kinds.fractal.amplitude", self.amplitude[0])
        check_positive("terrain.kinds.fractal.octaves", self.octaves)
        if not self.lacunarity > 1:
            raise ConfigError(f"terrain.kinds.fractal.lacunarity must be > 1, got {self.lacunarity}")
        if not 0 < self.gain <= 1:
            raise ConfigError(f"terrain.kinds.fractal.gain must be in (0, 1], got {self.gain}")
        check_positive("terrain.kinds.fractal.wavelength", self.wavelength)
        check_positive("terrain.kinds.fractal.blend", self.blend)


@dataclass
class KindParams:
    smooth: SlopeParams = field(default_factory=SlopeParams)
    rough: RoughParams = field(default_factory=RoughParams)
    discrete: DiscreteParams = field(default_factory=DiscreteParams)
    stairs: StairsParams = field(default_factory=StairsParams)
    fractal: FractalParams = field(default_factory=FractalParams)


# ------------------------------------------------------------------ tile geometry helpers


def cells(length: float, horizontal_scale: float) -> int:
    """A length in whole grid cells (at least one)."""
    return max(1, int(round(length / horizontal_scale)))


def ring(shape: tuple[int, int]) -> np.ndarray:
    """Chebyshev distance, in cells, of every sample from the tile's centre sample."""
    rows, cols = shape
    di = np.abs(np.arange(rows) - rows // 2)
    dj = np.abs(np.arange(cols) - cols // 2)
    return np.maximum(di[:, None], dj[None, :])


def _edge(shape: tuple[int, int]) -> int:
    """Cells from the centre sample to the nearest tile edge."""
    return min(shape) // 2


def _platform(platform_size: float, horizontal_scale: float) -> int:
    """Half the platform's width in cells: the platform is every sample with ring() <= this."""
    return cells(platform_size / 2, horizontal_scale)


def _blend_window(shape: tuple[int, int], horizontal_scale: float, platform_size: float, blend: float) -> np.ndarray:
    """0 on the platform and at the tile edge, rising linearly to 1 within `blend` metres of them."""
    r = ring(shape)
    width = cells(blend, horizontal_scale)
    inner = (r - _platform(platform_size, horizontal_scale)) / width
    outer = (_edge(shape) - r) / width
    return np.clip(inner, 0, 1) * np.clip(outer, 0, 1)


def _bilinear(coarse: np.ndarray, shape: tuple[int, int], step: int) -> np.ndarray:
    """Upsample a coarse grid whose samples are `step` cells apart to `shape` samples."""
    y, x = np.arange(shape[0]) / step, np.arange(shape[1]) / step
    i, j = y.astype(int), x.astype(int)
    fy, fx = (y - i)[:, None], (x - j)[None, :]
    top = coarse[np.ix_(i, j)] * (1 - fx) + coarse[np.ix_(i, j + 1)] * fx
    bottom = coarse[np.ix_(i + 1, j)] * (1 - fx) + coarse[np.ix_(i + 1, j + 1)] * fx
    return top * (1 - fy) + bottom * fy


def _gradient_noise(rng: np.random.Generator, shape: tuple[int, int], period: float) -> np.ndarray:
    """Perlin-style gradient noise with lattice spacing `period` cells, values within about +-0.7."""
    # A random lattice offset per call keeps octaves from all vanishing at the same points.
    y = np.arange(shape[0]) / period + rng.uniform()
    x = np.arange(shape[1]) / period + rng.uniform()
    i, j = y.astype(int), x.astype(int)
    fy, fx = y - i, x - j
    angle = rng.uniform(0, 2 * np.pi, (i[-1] + 2, j[-1] + 2))
    gy, gx = np.sin(angle), np.cos(angle)

    def corner(di: int, dj: int) -> np.ndarray:
        idx = np.ix_(i + di, j + dj)
        return gy[idx] * (fy - di)[:, None] + gx[idx] * (fx - dj)[None, :]

    def fade(t: np.ndarray) -> np.ndarray:  # Perlin's quintic: smooth in value and slope at lattice lines
        return t * t * t * (t * (6 * t - 15) + 10)

    u, v = fade(fx)[None, :], fade(fy)[:, None]
    top = corner(0, 0) * (1 - u) + corner(0, 1) * u
    bottom = corner(1, 0) * (1 - u) + corner(1, 1) * u
    return top * (1 - v) + bottom * v


# ------------------------------------------------------------------ the kinds


def smooth(rng: np.random.Generator, difficulty: float, shape: tuple[int, int], horizontal_scale: float,
           platform_size: float, params: SlopeParams, *, up: bool = True) -> np.ndarray:
    """A pyramid of slope `max_slope * difficulty` from the platform to the tile edge."""
    platform, edge = _platform(platform_size, horizontal_scale), _edge(shape)
    below_top = edge - np.clip(ring(shape), platform, edge)  # cells down from the platform's level
    down = params.max_slope * difficulty * horizontal_scale * below_top
    return -down if up else down


def rough(rng: np.random.Generator, difficulty: float, shape: tuple[int, int], horizontal_scale: float,
          platform_size: float, params: RoughParams, *, up: bool = True) -> np.ndarray:
    """The smooth pyramid plus uniform noise in +-noise, flat on the platform."""
    slope = smooth(rng, difficulty, shape, horizontal_scale, platform_size, SlopeParams(params.max_slope), up=up)
    step = cells(params.noise_step, horizontal_scale)
    coarse = rng.uniform(-params.noise, params.noise, (shape[0] // step + 2, shape[1] // step + 2))
    window = _blend_window(shape, horizontal_scale, platform_size, params.blend)
    return slope + _bilinear(coarse, shape, step) * window


def discrete(rng: np.random.Generator, difficulty: float, shape: tuple[int, int], horizontal_scale: float,
             platform_size: float, params: DiscreteParams) -> np.ndarray:
    """Rectangles (1-2 m) raised or sunk by the obstacle height or half of it, on flat ground."""
    height = params.min_height + params.height_gain * difficulty
    lo, hi = (min(cells(s, horizontal_scale), min(shape)) for s in params.size)
    sizes = rng.integers(lo, hi + 1, (params.count, 2))
    starts = rng.integers(0, np.array(shape) - sizes + 1)
    values = rng.choice(np.array([-height, -height / 2, height / 2, height]), params.count)
    heights = np.zeros(shape)
    for (r0, c0), (nr, nc), value in zip(starts, sizes, values):  # one slice per rectangle, later ones on top
        heights[r0:r0 + nr, c0:c0 + nc] = value
    heights[ring(shape) <= _platform(platform_size, horizontal_scale)] = 0.0
    return heights


def stairs(rng: np.random.Generator, difficulty: float, shape: tuple[int, int], horizontal_scale: float,
           platform_size: float, params: StairsParams, *, up: bool = True) -> np.ndarray:
    """Pyramid stairs, riser `min_riser + riser_gain * difficulty`, one tread per `tread` metres."""
    riser = params.min_riser + params.riser_gain * difficulty
    tread = cells(params.tread, horizontal_scale)
    platform, edge = _platform(platform_size, horizontal_scale), _edge(shape)
    step = (np.maximum(ring(shape) - platform, 0) + tread - 1) // tread  # 0 on the platform, 1 on the first tread
    last = (edge - platform + tread - 1) // tread  # the tread at the tile edge, at height 0
    down = riser * (last - np.minimum(step, last))
    return -down if up else down


def fractal(rng: np.random.Generator, difficulty: float, shape: tuple[int, int], horizontal_scale: float,
            platform_size: float, params: FractalParams) -> np.ndarray:
    """Summed gradient noise, scaled so the tile's peak-to-peak height is the level's amplitude."""
    lo, hi = params.amplitude
    amplitude = lo + (hi - lo) * difficulty
    period = params.wavelength / horizontal_scale
    noise = sum(params.gain ** o * _gradient_noise(rng, shape, period / params.lacunarity ** o)
                for o in range(params.octaves))
    noise = noise * _blend_window(shape, horizontal_scale, platform_size, params.blend)
    span = np.ptp(noise)
    return noise * (amplitude / span) if span > 0 else noise  # span 0: a tile with no room beside its platform


KIND_FUNCS: dict[str, Callable[..., np.ndarray]] = {
    "smooth": smooth, "rough": rough, "discrete": discrete, "stairs": stairs, "fractal": fractal,
}


def check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ConfigError(f"unknown terrain kind {kind!r}; allowed: {', '.join(KINDS)}")


def make_tile(kind: str, rng: np.random.Generator, difficulty: float, shape: tuple[int, int],
              horizontal_scale: float, platform_size: float, params: KindParams, up: bool = True) -> np.ndarray:
    """The heights of one tile of `kind`; `up` matters only for the directional kinds."""
    check_kind(kind)
    if not 0 <= difficulty <= 1:
        raise ConfigError(f"terrain difficulty {difficulty} is outside the allowed range 0-1")
    extra = {"up": up} if kind in DIRECTIONAL else {}
    return KIND_FUNCS[kind](rng, difficulty, shape, horizontal_scale, platform_size, getattr(params, kind), **extra)


__all__ = [
    "DIRECTIONAL", "KINDS", "DiscreteParams", "FractalParams", "KindParams", "RoughParams", "SlopeParams",
    "StairsParams", "cells", "check_kind", "discrete", "fractal", "make_tile", "ring", "rough", "smooth", "stairs",
]
