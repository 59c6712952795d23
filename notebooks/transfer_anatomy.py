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
# # Anatomy of the transfer
#
# What the best flat-ground gait knows (foot paths, motion vectors, leg phases),
# what the transferred individuals made from it look like next to random ones,
# and the rough-terrain fitness curves with and without transfer.

# %% tags=["parameters"]
run_dir = None  # a finished run folder; None: make a small one here
backend = "native"
save_dir = None

# %%
import mjx_hexapod  # noqa: F401
import jax
import jax.numpy as jnp
import numpy as np
from pathlib import Path

from mjx_hexapod import analysis, explore, operators, transfer, viz
from mjx_hexapod.task import evaluate
from mjx_hexapod import features as feat

run = explore.load_run(run_dir) if run_dir else explore.small_run()
cfg, res = run.config, run.results
best = run.gait("source")


def show(fig, name):
    if save_dir:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        fig.savefig(Path(save_dir) / name, dpi=100)
    return fig


# %% [markdown]
# ## The source gait's knowledge (Fig. 12, 13, Table III)

# %%
k = analysis.gait_knowledge(best, cfg)
show(viz.foot_path_figure(k["paths"]), "anatomy_foot_paths.png")
show(viz.motion_vector_figure(k["mean"], k["motion_vectors"], k["phases"]), "anatomy_motion_vectors.png")
print("phases:", np.round(k["phases"], 2), "groups:", k["groups"])

# %% [markdown]
# ## Transferred individuals next to random ones

# %%
f = feat.gait_features(best, cfg)[None]
key = jax.random.key(0)
transferred = transfer.transfer(f, key, cfg)
random = operators.init_population(key, cfg)[: cfg.transfer.n_transfer]
fit_t = evaluate(transferred, "rough", cfg.experiment.terrain_seed, backend, cfg)
fit_r = evaluate(random, "rough", cfg.experiment.terrain_seed, backend, cfg)
rows = []
for name, pop, fit in (("transferred", transferred, fit_t), ("random", random, fit_r)):
    _, c = feat.harmonics(jax.vmap(lambda g: feat.foot_paths(g, cfg))(pop).mean(0))
    rows.append((name, float(np.mean(fit.total)), float(np.max(fit.total)), float(np.mean(fit.failed)),
                 feat.phase_groups(feat.leg_phases(c))))
for name, mean, top, failed, groups in rows:
    print(f"{name:<12} mean f = {mean:6.3f}  best f = {top:6.3f}  failed = {failed:4.0%}  phase groups {groups}")
plt = viz._plt()
fig, ax = plt.subplots(figsize=(5, 3.5))
ax.hist([np.asarray(fit_t.total), np.asarray(fit_r.total)], label=["transferred", "random"], bins=10)
ax.set(xlabel="fitness on rough terrain (f, Eq. 2)", ylabel="individuals", title="Initial individuals")
ax.legend()
fig.tight_layout()
show(fig, "anatomy_initial_fitness.png")

# %% [markdown]
# ## The target task with and without transfer (Fig. 14)

# %%
t = res["target"]
show(viz.transfer_figure(t["transfer"]["best"], t["transfer"]["mean"], t["scratch"]["best"], t["scratch"]["mean"],
                         evaluations=t["evaluations"]), "anatomy_fig14.png")
print(analysis.summary_table(res))
