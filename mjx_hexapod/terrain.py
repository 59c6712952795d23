"""Terrains of paper IV.A: flat ground (source task) and rough ground (target task).

Rough ground is ``blocks_per_side**2`` (400) rectangular blocks laid in a
grid ("a reticular pattern") centred on the start, each side 10-20% of the
body length, with a random yaw and a height drawn from a range. Everything
is drawn from ``numpy.random.default_rng(seed)``, so a seed fixes the terrain.
Two MJCF representations exist (``terrain.representation``): ``"boxes"``
(400 box geoms, exact walls) and ``"hfield"`` (the same blocks rasterised
into a height field). See ``docs/design.md`` for why boxes are the default.

The grid can repeat ``terrain.tiles`` times per side (3: 3 x 3 copies of
the same 400 blocks), the periodic counterpart of the paper's "if the
robot reaches the boundary of the area, it is forced back to the centre".
The default is one grid (the paper's 400 blocks): the native simulator
pays for every static geom on every step (3,600 boxes cost 2.5x), and a
torso that leaves the grid counts as a failure (``left_area``).

MJX has no broadphase, so on MJX the blocks are not 3,600 geoms: each foot
and belly sphere collides with one *proxy* box that :func:`window_blocks`
moves, every physics step, onto the block of the grid cell under it. Where
``grid_pitch > 2 * (largest block half-diagonal + collider radius)`` (the
config checks it), a collider can only ever touch the block of its own
cell, so the contacts are exactly those of the full terrain
(``tests/test_contacts.py`` checks them against native MuJoCo).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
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


def tiled(blocks: Blocks, config: Config = DEFAULT) -> Blocks:
    """``terrain.tiles`` x ``tiles`` copies of the grid side by side, the original in the middle."""
    t = config.terrain
    span = t.blocks_per_side * t.grid_pitch
    half = (t.tiles - 1) // 2
    shifts = np.array([(i * span, j * span) for i in range(-half, half + 1) for j in range(-half, half + 1)])
    # the original tile first, so block k of tile 0 is block k of the grid
    shifts = shifts[np.argsort(np.abs(shifts).sum(1), kind="stable")]
    n = len(blocks.yaws)
    return Blocks(centres=(blocks.centres[None] + shifts[:, None]).reshape(-1, 2),
                  half_sizes=np.tile(blocks.half_sizes, (len(shifts), 1)), yaws=np.tile(blocks.yaws, len(shifts)))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BlockTable:
    """One grid's blocks as arrays for traced code: centres ``[N, 2]``, half sizes ``[N, 3]``, quats ``[N, 4]``."""

    centres: jax.Array
    half_sizes: jax.Array
    quats: jax.Array


def block_table(seed: int, config: Config = DEFAULT) -> BlockTable:
    b = make_blocks(seed, config)
    quats = np.stack([np.cos(b.yaws / 2), 0 * b.yaws, 0 * b.yaws, np.sin(b.yaws / 2)], -1)
    f = lambda x: jnp.asarray(x, jnp.float32)
    return BlockTable(f(b.centres), f(b.half_sizes), f(quats))


def window_blocks(table: BlockTable, points, config: Config = DEFAULT):
    """Pose and size of the block under each of ``points[M, 2]`` (world x, y), periodic over the tiles.

    Returns ``(pos[M, 3], quat[M, 4], half_size[M, 3])``; a point outside the
    tiled area gets a block 1 m below the floor (never touched).
    """
    t = config.terrain
    n, pitch = t.blocks_per_side, t.grid_pitch
    cell = jnp.round(points / pitch + (n - 1) / 2).astype(jnp.int32)  # [M, 2], grid index of the nearest centre
    tile = jnp.floor_divide(cell, n)
    local = cell - tile * n
    k = local[:, 0] * n + local[:, 1]
    centre = table.centres[k] + tile.astype(jnp.float32) * (n * pitch)
    half = table.half_sizes[k]
    inside = jnp.all(jnp.abs(tile) <= (t.tiles - 1) // 2, -1)
    z = jnp.where(inside, half[:, 2], -1.0)
    return jnp.concatenate([centre, z[:, None]], -1), table.quats[k], half
