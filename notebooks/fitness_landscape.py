# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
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
# 1. two joint angles of one posture,
# 2. the posture duration against the swing amplitude (joint 1),
# 3. the straight line from the best source gait to the best target gait.
#
# With `run_dir = None` a small run is made here first.

# %% tags=["parameters"]
run_dir = None  # a run folder from experiments/transfer.py; None: make a small one here
grid = 7  # points per axis of the 2-D slices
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
# ## 1. Two joint angles of posture 1 (leg 1, joints 1 and 2)

# %%
xs, ys, rec = explore.joint_slice(best, posture=0, joints=(0, 1), n=grid, terrain=terrain, backend=backend,
                                  config=cfg)
show(viz.landscape_figure(np.rad2deg(xs), np.rad2deg(ys), rec, "leg 1 joint 1 [deg]", "leg 1 joint 2 [deg]",
                          "Posture 1: leg 1 swing vs lift"), "landscape_joints.png")
i, j = np.unravel_index(np.argmax(rec["total"]), rec["total"].shape)
print(f"best point of the slice: f = {rec['total'][i, j]:.3f} at ({np.rad2deg(xs[i]):.1f}, {np.rad2deg(ys[j]):.1f}) deg")

# %% [markdown]
# ## 2. Posture duration against swing amplitude

# %%
durations = np.linspace(0.1, 0.3, grid)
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
