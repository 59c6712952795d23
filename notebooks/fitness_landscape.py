# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Fitness landscape around the best gait
#
# Loads a run folder read-only (safe while the run is still writing), takes its
# best source gait and plots the fitness of Eq. (2) and its three weighted terms
# over three slices, each evaluated as one batch:
#
# 1. two joint angles of one posture (pick posture, leg and joints with the
#    widgets below, or set them in the parameters cell),
# 2. the posture duration against the swing amplitude (joint 1),
# 3. the straight line from the best source gait to the best target gait.
#
# Cells whose rollout failed (fell, diverged, launched, left the area) are
# grey and hatched, outside the colour scale, with the causes counted in the
# legend: a failure is not a low fitness. With `run_dir = None` a small run is
# made here first.

# %% tags=["parameters"]
run_dir = None  # a run folder from experiments/transfer.py; None: make a small one here
grid = 41  # points per axis of the 2-D slices: 41 x 41 = 1,681 rollouts in one batched call
posture, leg, joints = 1, 1, (1, 2)  # the slice of section 1: posture 1, leg 1, joints 1 and 2 (paper numbering)
backend = "native"  # "native" on a CPU, "mjx" on a GPU
terrain = "flat"
save_dir = None  # write the figures as PNG here (None: only show them)

# %%
import mjx_hexapod  # noqa: F401  (CPU hang guard and headless GL, before jax)
import numpy as np
from pathlib import Path

from mjx_hexapod import explore, viz

run = explore.load_run(run_dir) if run_dir else explore.small_run()
cfg = run.config
print(run.path, "finished" if run.finished else "still running", f"{len(run.rows)} metrics rows")
best = run.gait("source")
print("best source gait:", int(best.length), "postures")


def show(fig, name):
    if save_dir:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        fig.savefig(Path(save_dir) / name, dpi=100)
    return fig


# %% [markdown]
# ## 1. Two joint angles of one posture

# %%
def joint_slice_figure(posture, leg, joint_a, joint_b, n=grid):
    ja, jb = explore.joint_index(leg, joint_a), explore.joint_index(leg, joint_b)
    xs, ys, rec = explore.joint_slice(best, posture=posture - 1, joints=(ja, jb), n=n, terrain=terrain,
                                      backend=backend, config=cfg)
    fig = viz.landscape_figure(np.rad2deg(xs), np.rad2deg(ys), rec, f"leg {leg} joint {joint_a} [deg]",
                               f"leg {leg} joint {joint_b} [deg]", f"Posture {posture}: leg {leg}, joints {joint_a} and {joint_b}")
    ok = np.where(rec["failed"], -np.inf, rec["total"])
    i, j = np.unravel_index(np.argmax(ok), ok.shape)
    print(f"best point of the slice: f = {rec['total'][i, j]:.3f} at ({np.rad2deg(xs[i]):.1f}, "
          f"{np.rad2deg(ys[j]):.1f}) deg; {int(rec['failed'].sum())} of {rec['failed'].size} cells failed")
    return fig


show(joint_slice_figure(min(posture, int(best.length)), leg, *joints), "landscape_joints.png")

# %% [markdown]
# Pick another slice without writing code (needs `ipywidgets`, part of the `notebook` extra):

# %%
try:
    import ipywidgets as widgets

    widgets.interact_manual(
        lambda posture, leg, joint_a, joint_b: joint_slice_figure(posture, leg, joint_a, joint_b),
        posture=widgets.IntSlider(1, 1, int(best.length)), leg=widgets.IntSlider(1, 1, 6),
        joint_a=widgets.IntSlider(1, 1, 3), joint_b=widgets.IntSlider(2, 1, 3))
except ImportError:
    print("pip install ipywidgets (or the project's [notebook] extra) for the interactive slice")

# %% [markdown]
# ## 2. Posture duration against swing amplitude

# %%
durations = np.linspace(0.1, 0.3, min(grid, 9))  # each duration is one batched call (it fixes the schedule)
swings = np.linspace(0.0, 2.0, grid)
rec2 = explore.duration_swing_slice(best, durations, swings, terrain=terrain, backend=backend, config=cfg)
show(viz.landscape_figure(durations, swings, rec2, "posture duration [s]", "swing factor (joint 1 x)",
                          "Duration vs swing amplitude"), "landscape_duration_swing.png")

# %% [markdown]
# ## 3. From the best source gait to the best target gait

# %%
if run.results is not None and "target" in run.results:
    other = run.gait("target_transfer")
    ts, rec3 = explore.line_slice(best, other, n=grid + 4, terrain="rough", seed=cfg.experiment.terrain_seed,
                                  backend=backend, config=cfg)
    show(viz.line_figure(ts, rec3, "Source best (t=0) to target best (t=1), on the rough terrain"),
         "landscape_line.png")
    print("f along the line:", np.round(rec3["total"], 3))
