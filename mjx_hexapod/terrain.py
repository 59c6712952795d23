"""Terrains of paper IV.A: flat ground (source task) and rough ground (target task).

Rough ground is ``blocks_per_side**2`` (400) rectangular blocks laid in a
grid ("a reticular pattern") centred on the start, each side 10-20% of the
body length, with a random yaw and a height drawn from a range. Everything
is drawn from ``numpy.random.default_rng(seed)``, so a seed fixes the terrain.
Two MJCF representations exist (``terrain.representation``): ``"boxes"``
(400 box geoms, exact walls) and ``"hfield"`` (the same blocks rasterised
into a height field). See ``docs/terrain.md`` for why boxes are the default.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjx_hexapod.config import DEFAULT, Config


@dataclasses.dataclass(frozen=True)
class Blocks:
    """The rough terrain's blocks: centres ``[N, 2]``, half sizes ``[N, 3]``, yaws ``[N]``."""

    centres: np.ndarray
    half_sizes: np.ndarray
    yaws: np.ndarray

    @property
    def heights(self) -> np.ndarray:
        return 2 * self.half_sizes[:, 2]


def area_half_width(config: Config = DEFAULT) -> float:
    """Distance from the centre to the edge of the block area (m)."""
    t = config.terrain
    return t.blocks_per_side * t.grid_pitch / 2


def make_blocks(seed: int, config: Config = DEFAULT) -> Blocks:
    """Draw the rough terrain's blocks for ``seed`` (deterministic)."""
    t, r = config.terrain, config.robot
    rng = np.random.default_rng(np.random.SeedSequence([20240601, int(seed)]))
    n = t.blocks_per_side
    coords = (np.arange(n) - (n - 1) / 2) * t.grid_pitch
    gx, gy = np.meshgrid(coords, coords, indexing="ij")
    centres = np.stack([gx.ravel(), gy.ravel()], -1)
    lo, hi = t.block_size_frac
    sides = rng.uniform(lo, hi, size=(n * n, 2)) * r.body_length
    heights = rng.uniform(t.block_height[0], t.block_height[1], size=n * n)
    yaws = rng.uniform(0.0, np.pi, size=n * n)
    half = np.concatenate([sides / 2, heights[:, None] / 2], -1)
    return Blocks(centres=centres, half_sizes=half, yaws=yaws)


def height_map(blocks: Blocks, half_width: float, cell: float) -> tuple[np.ndarray, float]:
    """Rasterise blocks into a square grid of heights.

    Returns ``(heights[nrow, ncol], half_width)``; row index runs along y, as
    MuJoCo's height fields do, and the grid covers ``[-half_width, half_width]^2``.
    """
    n = int(round(2 * half_width / cell)) + 1
    xs = np.linspace(-half_width, half_width, n)
    x, y = np.meshgrid(xs, xs, indexing="xy")  # [row=y, col=x]
    h = np.zeros_like(x)
    for (cx, cy), (hx, hy, hz), yaw in zip(blocks.centres, blocks.half_sizes, blocks.yaws):
        c, s = np.cos(yaw), np.sin(yaw)
        dx, dy = x - cx, y - cy
        u = c * dx + s * dy
        v = -s * dx + c * dy
        inside = (np.abs(u) <= hx) & (np.abs(v) <= hy)
        h = np.where(inside, np.maximum(h, 2 * hz), h)
    return h, half_width
