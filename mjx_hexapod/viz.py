"""Figures as in the paper (Fig. 10-14) and headless videos, shared by scripts and notebooks.

Figures take plain arrays and return a matplotlib ``Figure``; shaded bands
are 95% Student-t intervals of the mean over seeds (each figure says so).
Videos are rendered by :mod:`mjx_hexapod.render` in a separate process.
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


BAND_NOTE = "lines: mean over seeds; shaded: 95% interval of the mean"


def _curve(ax, x, curves, label, style="-", color=None):
    m, lo, hi = band(curves)
    (line,) = ax.plot(x, m, style, label=label, color=color)
    ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())


def _note(ax, n):
    ax.text(0.01, 0.01, f"{BAND_NOTE} ({n} seeds)", transform=ax.transAxes, fontsize=7, color="0.35",
            va="bottom", ha="left")


def fitness_figure(best, mean, title="Fitness on flat terrain (Fig. 10)", x=None, xlabel="generation"):
    """Best (solid) and population-mean (dotted) fitness, ``[runs, generations + 1]`` each."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(np.shape(best)[1]) if x is None else x
    _curve(ax, x, best, "best of the population")
    _curve(ax, x, mean, "population mean", ":")
    ax.set(xlabel=xlabel, ylabel="fitness f (Eq. 2)", title=title)
    ax.legend()
    _note(ax, np.shape(best)[0])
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
    _note(ax, c.shape[0])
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
    """Arrows of each leg's motion vector ``vectors[6, 3]`` at its mean foot position ``means[6, 3]``.

    Labels sit outward of each foot (away from the body's centre), and the
    axes cover every arrow and label.
    """
    plt = _plt()
    m, v = np.asarray(means), np.asarray(vectors)
    tails, heads = m[:, :2] - v[:, :2] / 2, m[:, :2] + v[:, :2] / 2
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.quiver(tails[:, 0], tails[:, 1], v[:, 0], v[:, 1], angles="xy", scale_units="xy", scale=1, width=0.006)
    ax.plot(m[:, 0], m[:, 1], "o", ms=3, color="C3")
    for leg in range(m.shape[0]):
        label = f"leg {leg + 1}" + (f"\nphase {phases[leg]:.2f}" if phases is not None else "")
        outward = np.sign(m[leg, 1]) or 1.0
        ax.annotate(label, m[leg, :2], textcoords="offset points", xytext=(0, 14 * outward), fontsize=8,
                    ha="center", va="bottom" if outward > 0 else "top")
    pts = np.concatenate([tails, heads, m[:, :2]])
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.25 * max(hi - lo) + 0.03
    ax.set(xlim=(lo[0] - pad, hi[0] + pad), ylim=(lo[1] - pad, hi[1] + pad))
    ax.set(xlabel="x (forward) [m]", ylabel="y (left) [m]", title=title, aspect="equal")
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
    ax.set(xlabel="generation" if evaluations is None else "evaluations (target task)", ylabel="fitness f (Eq. 2)",
           title=title)
    ax.legend(fontsize=8)
    _note(ax, np.shape(transfer_best)[0])
    fig.tight_layout()
    return fig


COMPONENTS = (("total", "f (Eq. 2)"), ("heading", "eta_a f_a"), ("posture", "eta_q f_q"), ("distance", "eta_d f_d"))


def landscape_figure(xs, ys, record, xlabel, ylabel, title="Fitness landscape"):
    """Heat maps of f and its three weighted terms over a 2-D slice, ``record[name][len(xs), len(ys)]``.

    Cells where the rollout failed (``record["failed"]``, with ``record["cause"]``
    naming why) are drawn grey and hatched, outside the colour scale, so a
    failure is never read as low fitness.
    """
    plt = _plt()
    from matplotlib.patches import Patch

    failed = np.asarray(record.get("failed", np.zeros(np.shape(record["total"]), bool)), bool)
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    extent = (xs[0], xs[-1], ys[0], ys[-1])
    for ax, (key, label) in zip(axes, COMPONENTS):
        vals = np.ma.masked_array(np.asarray(record[key], float), failed)
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
        im = ax.imshow(vals.T, origin="lower", aspect="auto", cmap=cmap, extent=extent, interpolation="nearest")
        if failed.any():
            ax.contourf(np.linspace(xs[0], xs[-1], failed.shape[0]), np.linspace(ys[0], ys[-1], failed.shape[1]),
                        failed.T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["////"])
        ax.set(xlabel=xlabel, ylabel=ylabel, title=label)
        fig.colorbar(im, ax=ax, shrink=0.85)
    if failed.any():
        causes = record.get("cause")
        named = ""
        if causes is not None:
            kinds, counts = np.unique(np.asarray(causes)[failed], return_counts=True)
            named = ": " + ", ".join(f"{k} {c}" for k, c in zip(kinds, counts))
        fig.legend(handles=[Patch(facecolor="0.8", hatch="////", label=f"failed rollout ({int(failed.sum())} cells{named})")],
                   loc="lower center", fontsize=8, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.06 if failed.any() else 0, 1, 1))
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
