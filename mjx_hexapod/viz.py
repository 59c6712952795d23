"""Figures as in the paper (Fig. 10-14) and headless videos, shared by scripts and notebooks.

Figures take plain arrays and return a matplotlib ``Figure``; bands are 95%
Student-t intervals of the mean over seeds. Videos render with MuJoCo's
``Renderer``; headless machines need ``MUJOCO_GL=egl`` (or ``osmesa``), which
:func:`render_gait` sets when no display is present.
"""

from __future__ import annotations

import math
import os

import numpy as np


def _plt():
    import matplotlib

    if not os.environ.get("DISPLAY") and "inline" not in matplotlib.get_backend():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def band(curves):
    """Mean and 95% t-interval over axis 0 of ``curves[seeds, T]``: ``(mean, lo, hi)``."""
    from scipy import stats

    c = np.asarray(curves, float)
    mean = c.mean(0)
    if c.shape[0] < 2:
        return mean, mean, mean
    half = stats.t.ppf(0.975, c.shape[0] - 1) * c.std(0, ddof=1) / math.sqrt(c.shape[0])
    return mean, mean - half, mean + half


def _curve(ax, x, curves, label, style="-", color=None):
    m, lo, hi = band(curves)
    (line,) = ax.plot(x, m, style, label=label, color=color)
    ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())


def fitness_figure(best, mean, title="Fitness on flat terrain (Fig. 10)", x=None, xlabel="generation"):
    """Best (solid) and population-mean (dotted) fitness, ``[runs, generations + 1]`` each."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(np.shape(best)[1]) if x is None else x
    _curve(ax, x, best, "best")
    _curve(ax, x, mean, "population mean", ":")
    ax.set(xlabel=xlabel, ylabel="fitness f (Eq. 2)", title=title)
    ax.legend()
    fig.tight_layout()
    return fig


def posture_count_figure(counts, min_postures=3, title="Individuals by number of postures (Fig. 11)"):
    """Percentage of the population with each posture count, ``counts[runs, generations + 1, K]``."""
    plt = _plt()
    c = np.asarray(counts, float)
    pct = 100 * c / c.sum(-1, keepdims=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(c.shape[1])
    for k in range(c.shape[2]):
        _curve(ax, x, pct[:, :, k], f"{min_postures + k} postures")
    ax.set(xlabel="generation", ylabel="% of population", title=title, ylim=(0, 100))
    ax.legend()
    fig.tight_layout()
    return fig


def foot_path_figure(paths, title="Foot paths over one cycle (Fig. 12)"):
    """Each foot's path ``paths[M, 6, 3]`` (body frame): top view and side view."""
    plt = _plt()
    p = np.asarray(paths)
    closed = np.concatenate([p, p[:1]], 0)
    fig, (top, side) = plt.subplots(1, 2, figsize=(10, 4))
    for leg in range(p.shape[1]):
        top.plot(closed[:, leg, 0], closed[:, leg, 1], "-o", ms=3, label=f"leg {leg + 1}")
        side.plot(closed[:, leg, 0], closed[:, leg, 2], "-o", ms=3, label=f"leg {leg + 1}")
    top.set(xlabel="x (forward) [m]", ylabel="y (left) [m]", title="top view", aspect="equal")
    side.set(xlabel="x (forward) [m]", ylabel="z (up) [m]", title="side view")
    side.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def motion_vector_figure(means, vectors, phases=None, title="Motion vectors of the feet (Fig. 13)"):
    """Arrows of each leg's motion vector ``vectors[6, 3]`` at its mean foot position ``means[6, 3]``."""
    plt = _plt()
    m, v = np.asarray(means), np.asarray(vectors)
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.quiver(m[:, 0] - v[:, 0] / 2, m[:, 1] - v[:, 1] / 2, v[:, 0], v[:, 1], angles="xy", scale_units="xy", scale=1,
              width=0.006)
    for leg in range(m.shape[0]):
        label = f"leg {leg + 1}" + (f"\nphase {phases[leg]:.2f}" if phases is not None else "")
        ax.annotate(label, m[leg, :2], textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.set(xlabel="x (forward) [m]", ylabel="y (left) [m]", title=title, aspect="equal")
    ax.margins(0.3)
    fig.tight_layout()
    return fig


def transfer_figure(transfer_best, transfer_mean, scratch_best, scratch_mean, evaluations=None,
                    title="Rough terrain with and without transfer (Fig. 14)"):
    """The target task's curves ``[seeds, generations + 1]`` for both conditions."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(np.shape(transfer_best)[1]) if evaluations is None else np.asarray(evaluations)
    _curve(ax, x, transfer_best, "transfer: best", "-", "C0")
    _curve(ax, x, transfer_mean, "transfer: mean", ":", "C0")
    _curve(ax, x, scratch_best, "no transfer: best", "--", "C3")
    _curve(ax, x, scratch_mean, "no transfer: mean", "-.", "C3")
    ax.set(xlabel="generation" if evaluations is None else "evaluations", ylabel="fitness f (Eq. 2)", title=title)
    ax.legend()
    fig.tight_layout()
    return fig


def _ensure_gl() -> None:
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def render_gait(chromosome, terrain: str = "flat", seed: int = 0, config=None, seconds: float | None = None,
                fps: int = 20, width: int = 320, height: int = 240) -> np.ndarray:
    """Frames ``[T, H, W, 3]`` uint8 of one chromosome walking (native MuJoCo, tracking camera)."""
    _ensure_gl()
    import mujoco

    from mjx_hexapod import constants, robot
    from mjx_hexapod.config import DEFAULT
    from mjx_hexapod.genome import control_schedule

    config = DEFAULT if config is None else config
    model = robot.make_model(terrain, seed, config)
    data = mujoco.MjData(model)
    data.qpos[:] = robot.initial_qpos(model, config)
    ctrl = np.asarray(control_schedule(chromosome, config))
    total = ctrl.shape[0] if seconds is None else min(ctrl.shape[0], int(seconds / model.opt.timestep))
    every = max(1, int(round(1.0 / (fps * model.opt.timestep))))
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for i in range(total):
            data.ctrl[:] = ctrl[i]
            mujoco.mj_step(model, data)
            if i % every == 0:
                renderer.update_scene(data, camera=constants.TRACK_CAMERA)
                frames.append(renderer.render().copy())
    return np.stack(frames)


def write_video(frames, path, fps: int = 20) -> str:
    """Write frames as MP4 (imageio-ffmpeg) or GIF (by the suffix of ``path``); returns the path."""
    import imageio.v2 as imageio

    path = str(path)
    if path.endswith(".gif"):
        imageio.mimsave(path, list(frames), duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(path, list(frames), fps=fps, macro_block_size=8)
    return path


COMPONENTS = (("total", "f (Eq. 2)"), ("heading", "eta_a f_a"), ("posture", "eta_q f_q"), ("distance", "eta_d f_d"))


def landscape_figure(xs, ys, record, xlabel, ylabel, title="Fitness landscape"):
    """Heat maps of f and its three weighted terms over a 2-D slice, ``record[name][len(xs), len(ys)]``."""
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, (key, label) in zip(axes, COMPONENTS):
        im = ax.imshow(np.asarray(record[key]).T, origin="lower", aspect="auto", cmap="viridis",
                       extent=(xs[0], xs[-1], ys[0], ys[-1]))
        ax.set(xlabel=xlabel, ylabel=ylabel, title=label)
        fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def line_figure(ts, record, title="Fitness along the line between two gaits", xlabel="t (0: first gait, 1: second)"):
    """f and its three weighted terms along a 1-D slice."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in COMPONENTS:
        ax.plot(ts, record[key], "-o" if key == "total" else "--", ms=3, label=label)
    ax.set(xlabel=xlabel, ylabel="fitness", title=title)
    ax.legend()
    fig.tight_layout()
    return fig
