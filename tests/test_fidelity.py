"""The fidelity check on the shared smoke run's best gaits (native backend only, so no MJX compile here)."""

import json

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import analysis, evaluation, pipeline
from mjx_hexapod.config import override
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.store import RunStore


def test_fidelity_separates_start_luck_from_the_simulator(smoke_run):
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    store = RunStore.open(out)
    store.config = override(store.config, {"experiment.fidelity_starts": 2})
    exp = pipeline.Experiment(store, "native", progress=False)
    groups = {}
    for name, rec in res["best_gaits"].items():
        g = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
        groups[name] = ("source" if name == "source" else "target", g, rec["ga_fitness"])
    fid = evaluation.fidelity_checks(groups, exp, jax.random.key(3), other_backend="native")
    assert set(fid) == {"source", "target_transfer", "target_scratch", "overall"}
    assert set(fid["source"]) == {"same_starts", "other_backend", "converged", "fresh_starts"}
    assert set(fid["target_scratch"]) == {"same_starts", "other_backend", "converged", "fresh_starts", "unseen_terrains"}
    for name, checks in fid.items():
        if name == "overall":
            continue
        ga = np.asarray(groups[name][2], float)
        for c, v in checks.items():
            np.testing.assert_allclose(v["drop"], evaluation.relative_drop(ga, v["re"]), rtol=1e-6)
        # the "other" backend is the same one here: from the same starts it must give the same numbers
        assert checks["other_backend"]["re"] == checks["same_starts"]["re"]
        assert checks["other_backend"]["vs_same_starts"]["worst_drop"] == 0.0
        assert checks["converged"]["timestep"] == exp.config.control.timestep / 2
        assert checks["converged"]["solver_iterations"] == evaluation.FIDELITY_ITERATIONS
    # the source gaits on flat ground: the converged solver changes f by a few per cent, not more
    assert abs(fid["source"]["converged"]["vs_same_starts"]["median_drop"]) < 0.1
    assert fid["source"]["fresh_starts"]["rollouts"] == 2 * 2 * exp.config.fitness.samples  # 2 gaits x 2 starts x E
    text = analysis.summary_table({"fidelity": fid})
    assert "same_starts median" in text and "converged median" in text and "[+0.0% / +0.0%]" in text
