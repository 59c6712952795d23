"""Pure functions from a run's histories and evaluations to the results dict (no simulation, no files).

``results(history, config, tasks, evals, backend)`` assembles what
``results.json`` holds: the curves of Fig. 10, 11 and 14, the transfer
metrics with their statistics (:mod:`mjx_hexapod.metrics`), the
generalisation to unseen terrains, the fidelity checks and the best gaits
with their knowledge (Fig. 12, 13, Table III).
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from mjx_hexapod import features as feat
from mjx_hexapod import metrics
from mjx_hexapod.config import Config
from mjx_hexapod.fitness import CAUSES
from mjx_hexapod.genome import Chromosome


def per_seed(x, seeds: int, trials: int):
    """Source curves ``[G+1, seeds*trials]`` to ``[seeds, G+1]`` (mean over a seed's trials)."""
    return np.asarray(x, float).T.reshape(seeds, trials, -1).mean(1)


def _knowledge_arrays(chromosome, config: Config):
    """Foot paths, their mean, motion vectors and leg phases of one gait (JAX arrays)."""
    paths = feat.foot_paths(chromosome, config)
    mean, c = feat.harmonics(paths)
    return paths, mean, feat.motion_vectors(c), feat.leg_phases(c)


def _knowledge(paths, mean, vectors, phases, config: Config) -> dict:
    phases = np.asarray(phases)
    return {"paths": np.asarray(paths), "mean": np.asarray(mean), "motion_vectors": np.asarray(vectors),
            "phases": phases, "groups": feat.phase_groups(phases, config.transfer.phase_tolerance_deg)}


def gait_knowledge(chromosome, config: Config) -> dict:
    """Foot paths, motion vectors, phases and phase groups of one gait (numpy)."""
    return _knowledge(*_knowledge_arrays(chromosome, config), config)


@functools.partial(jax.jit, static_argnums=1)
def _batch_knowledge_arrays(chromosomes, config: Config):
    return jax.vmap(lambda c: _knowledge_arrays(c, config))(chromosomes)


def batch_knowledge(chromosomes, config: Config) -> list[dict]:
    """:func:`gait_knowledge` of every gait of ``Chromosome[N]``, in one compiled program (a run's report
    would otherwise dispatch and, in a fresh process, compile each small operation of it one by one)."""
    arrays = [np.asarray(x) for x in _batch_knowledge_arrays(chromosomes, config)]
    return [_knowledge(*(x[i] for x in arrays), config) for i in range(arrays[0].shape[0])]


def failures(history: dict) -> dict:
    """Failed rollouts by cause over the whole task, and the failed share of all rollouts."""
    f = np.asarray(history["failures"]).sum((0, 1))
    n = int(np.asarray(history["samples"]).sum())
    return {"by_cause": {c: int(v) for c, v in zip(CAUSES, f)}, "rollouts": n,
            "failed_share": float(f.sum() / max(n, 1))}


def gait_record(gaits, ga_fitness, fitness=None) -> dict:
    """A best gait as saved: its postures, lengths, GA fitness and the fitness reported for it (the validation
    score where the gait was validated, else the GA fitness)."""
    ga = np.asarray(ga_fitness, float).tolist()
    return {"postures": np.asarray(gaits.postures).tolist(), "length": np.asarray(gaits.length).tolist(),
            "ga_fitness": ga, "fitness": ga if fitness is None else np.asarray(fitness, float).tolist()}


def gaits_from_records(*records: dict) -> Chromosome:
    """The inverse of :func:`gait_record`: the gaits of one or more saved records (``results.json``
    ``best_gaits``), in order, as one batch."""
    return Chromosome(np.concatenate([np.asarray(r["postures"], np.float32) for r in records]),
                      np.concatenate([np.asarray(r["length"], np.int32) for r in records]))


def validation_section(val: dict) -> dict:
    """The validation record (:func:`mjx_hexapod.evaluation.validate`) and the asymptotic comparison on the
    scored fitness: each seed's validated best gait with transfer against without."""
    t = np.asarray(val["target_transfer"]["fitness"], float)
    s = np.asarray(val["target_scratch"]["fitness"], float)
    return {**val, "difference": metrics.paired_stats(t, s)}


def source_section(hs: dict, config: Config) -> dict:
    e = config.experiment
    seeds, trials = e.seeds, e.source_trials
    counts = np.asarray(hs["posture_counts"])
    return {
        "best": per_seed(hs["best"], seeds, trials).tolist(),
        "mean": per_seed(hs["mean"], seeds, trials).tolist(),
        "trials_best": np.asarray(hs["best"]).T.reshape(seeds, trials, -1).tolist(),
        "posture_counts": counts.transpose(1, 0, 2).reshape(seeds, trials, -1, counts.shape[-1]).sum(1).tolist(),
        "evaluations": np.asarray(hs["evaluations"])[:, 0].tolist(),
        "failed": int(np.asarray(hs["failures"]).sum()),
        "failures": failures(hs),
    }


def generalisation_section(gen: dict, trained_transfer, trained_scratch, seeds_list) -> dict:
    t, s = np.asarray(gen["target_transfer"]), np.asarray(gen["target_scratch"])
    return {"terrain_seeds": list(seeds_list), "transfer": t.tolist(), "scratch": s.tolist(),
            "transfer_mean": float(t.mean()), "scratch_mean": float(s.mean()),
            "trained_terrain": {"transfer": list(map(float, trained_transfer)),
                                "scratch": list(map(float, trained_scratch))},
            "test": metrics.paired_test(t.mean(1), s.mean(1)),
            "effect_size": metrics.rank_biserial(t.mean(1), s.mean(1))}


def results(history: dict, config: Config, tasks, evals: dict, backend: str) -> dict:
    """The results dict of a finished run (see the module docstring)."""
    from mjx_hexapod.evaluation import terrain_seeds

    e = config.experiment
    seeds = e.seeds
    hs = history["source"]
    res = {"backend": backend, "config": config.to_dict(),
           "evaluations": np.asarray(hs["evaluations"])[:, 0].tolist(),
           "source": source_section(hs, config)}
    best = evals["best"]
    _, src_gaits, src_fit = best["source"]
    knowledge = batch_knowledge(src_gaits, config)
    res["source"]["phases"] = [k["phases"].tolist() for k in knowledge]
    res["source"]["phase_groups"] = [k["groups"].tolist() for k in knowledge]
    res["best_gaits"] = {"source": gait_record(src_gaits, src_fit)}
    if "target" in tasks:
        ht = history["target"]
        tb, sb = np.asarray(ht["best"]).T[:seeds], np.asarray(ht["best"]).T[seeds:]
        tm, sm = np.asarray(ht["mean"]).T[:seeds], np.asarray(ht["mean"]).T[seeds:]
        evals_target = np.asarray(ht["evaluations"])[:, 0].tolist()
        source_cost = float(np.asarray(hs["evaluations"])[-1, 0]) * e.source_trials
        m = metrics.transfer_metrics(tb, sb, evals_target, config.fitness.worst, e.threshold_frac, source_cost)
        res["target"] = {"transfer": {"best": tb.tolist(), "mean": tm.tolist()},
                         "scratch": {"best": sb.tolist(), "mean": sm.tolist()},
                         "evaluations": evals_target, "failed": int(np.asarray(ht["failures"]).sum()),
                         "failures": failures(ht)}
        res["metrics"] = m
        res["verdict"] = metrics.verdict(m)
        val = evals.get("validation")
        for name in ("target_transfer", "target_scratch"):
            _, g, f = best[name]
            res["best_gaits"][name] = gait_record(g, val[name]["ga"], f) if val else gait_record(g, f)
        if val:
            res["validation"] = validation_section(val)
        if "generalisation" in evals:
            res["generalisation"] = generalisation_section(evals["generalisation"], tb[:, -1], sb[:, -1],
                                                           terrain_seeds(config))
        else:
            res["generalisation"] = {}
    if "fidelity" in evals:
        res["fidelity"] = evals["fidelity"]
    if "initial_check" in evals:
        res["initial_check"] = evals["initial_check"]
    if "features" in evals:  # what the target's initial populations were built from (post-hoc looks rebuild them)
        res["transfer_features"] = np.asarray(evals["features"], np.float32).astype(float).tolist()  # exact
    res["_knowledge"] = knowledge  # numpy, for the writers; removed before results.json
    return res


def summary_table(res: dict) -> str:
    """The printed summary: transfer metrics with intervals, effect sizes, exact and Holm p; generalisation;
    fidelity; failures."""
    lines = []
    if "metrics" in res:
        m, v = res["metrics"], res["verdict"]
        rows = [("jumpstart", "fitness"), ("time_to_threshold", "evaluations saved"),
                ("asymptotic", "fitness"), ("area_ratio", "ratio")]
        lines += [f"{'metric':<18} {'mean':>9} {'95% CI (bootstrap)':>22} {'effect':>7} {'p exact':>8} {'p Holm':>7}"
                  f" {'min p':>6}  verdict", "-" * 100]
        for key, unit in rows:
            x = m[key]
            ci = f"[{x['ci95'][0]:.3f}, {x['ci95'][1]:.3f}]"
            lines.append(f"{key:<18} {x['mean']:>9.3f} {ci:>22} {x['effect_size']:>7.2f} {x['p_value']:>8.3g} "
                         f"{x['p_holm']:>7.3g} {x['min_p']:>6.3g}  {v[key]['says']} ({unit})")
        tc = m["total_cost"]
        lines.append(f"total cost (source's {tc['source_evaluations']:.0f} evaluations per seed counted): "
                     f"time to threshold {tc['time_to_threshold']['mean']:.0f} evaluations saved "
                     f"(p = {tc['time_to_threshold']['p_value']:.3g}), area ratio {tc['area_ratio']['mean']:.3f} "
                     f"(p = {tc['area_ratio']['p_value']:.3g})")
        lines.append(f"threshold: f >= {m['threshold']:.3f}; censored time-to-threshold runs: "
                     f"{m['time_to_threshold']['censored']}")
        if not any(v[k]["testable"] for k in v):
            lines.append(f"NOTE: with {len(m['jumpstart']['per_seed'])} seeds no metric can reach p < 0.05 "
                         "(exact test): this run can show a direction, not significance; use more seeds.")
        g = res.get("generalisation") or {}
        if g:
            lines.append(f"generalisation to {len(g['terrain_seeds'])} unseen terrains: transfer "
                         f"{g['transfer_mean']:.3f}, scratch {g['scratch_mean']:.3f} (p = {g['test']['p_value']:.3g})")
    val = res.get("validation")
    if val:
        n = len(val["target_transfer"]["rank"]) + len(val["target_scratch"]["rank"])
        moved = sum(int(x > 0) for g in ("target_transfer", "target_scratch") for x in val[g]["rank"])
        d = val["difference"]
        on = f" ({val['backend']})" if "backend" in val else ""  # records before validation_backend name none
        lines.append(f"validation: each target run's best gait chosen among its {val['candidates']} best by GA "
                     f"fitness on {val['rollouts_per_gait']} fresh rollouts and scored on {val['rollouts_per_gait']} "
                     f"others{on}; the GA's best lost {val['target_transfer']['median_ga_best_drop']:+.1%} (transfer) "
                     f"and {val['target_scratch']['median_ga_best_drop']:+.1%} (scratch) of its GA fitness "
                     f"there (median); another candidate chosen in {moved} of {n} runs; scored fitness, "
                     f"transfer - scratch: {d['mean']:+.3f} (p = {d['p_value']:.3g})")
    fid = res.get("fidelity")
    if fid:
        lines.append("fidelity (best gaits simulated again; drop = (reported - re-evaluated) / |reported|, the "
                     "reported fitness being the GA fitness, or the validation score of validated target gaits; "
                     "in brackets the drop against the run's own physics from the same starts, i.e. what the "
                     "simulator changes):")
        for name, checks in fid.items():
            if name == "overall":
                continue
            parts = []
            for c, v in checks.items():
                vs = v.get("vs_same_starts")
                sim = f" [{vs['median_drop']:+.1%} / {vs['worst_drop']:+.1%}]" if vs else ""
                parts.append(f"{c} median {v['median_drop']:+.1%} worst {v['worst_drop']:+.1%}{sim} "
                             f"failed rollouts {v['failed_rollouts']}/{v['rollouts']}")
            lines.append(f"  {name:<16} " + "; ".join(parts))
    for which, text in (("final", "final best target gait (asymptotic)"),
                        ("initial", "initial best target gait (jumpstart)")):
        second = second_look_rows(res, which)
        if second:
            lines.append(f"second look at each seed's {text}, transfer - scratch, re-simulated: "
                         + "; ".join(f"{label} {d['mean']:+.3f} (p = {d['p_value']:.3g})"
                                     for label, _, _, d in second))
    ic = res.get("initial_check")
    if ic and "max_abs_difference" in ic:
        lines.append(f"initial populations rebuilt and evaluated again ({ic['backend']}): best per run within "
                     f"{ic['max_abs_difference']:.2g} of the recorded generation 0"
                     + ("" if ic["same_best"] else " (NOT the recorded values)"))
    for task in ("source", "target"):
        f = (res.get(task) or {}).get("failures")
        if f:
            causes = ", ".join(f"{c} {n}" for c, n in f["by_cause"].items() if n)
            lines.append(f"{task} task: {100 * f['failed_share']:.1f}% of {f['rollouts']} rollouts failed"
                         + (f" ({causes})" if causes else ""))
    return "\n".join(lines)


SECOND_LOOK = {"same_starts": "run's physics, new starts", "fresh_starts": "run's physics, more new starts",
               "other_backend": "other backend", "converged": "converged solver, dt/2",
               "unseen_terrains": "unseen terrains"}


SECOND_LOOK_GROUPS = {"final": ("target_transfer", "target_scratch"),
                      "initial": ("initial_transfer", "initial_scratch")}


def second_look_rows(res: dict, which: str = "final") -> list:
    """A transfer measure again on re-evaluated fitness: each seed's best target gait with transfer against
    without, re-simulated by every fidelity check. ``which``: "final" (the final best gaits: the asymptotic
    comparison) or "initial" (the initial populations' best: the jumpstart). ``[(check, transfer mean,
    scratch mean, paired difference stats)]``; empty where the fidelity section lacks the groups."""
    fid = res.get("fidelity") or {}
    gt, gs = SECOND_LOOK_GROUPS[which]
    if gt not in fid or gs not in fid:
        return []
    rows = []
    for check, label in SECOND_LOOK.items():
        if check in fid[gt] and check in fid[gs]:
            t = np.asarray(fid[gt][check]["re"], float)
            sc = np.asarray(fid[gs][check]["re"], float)
            rows.append((label, float(t.mean()), float(sc.mean()), metrics.paired_stats(t, sc)))
    return rows


# The fidelity issue's bars on the best gaits' re-evaluations ("Done when"): (bar, check, groups, measure, limit);
# a bar is met where every group's measure is at most the limit
FIDELITY_GROUPS = ("source", "target_transfer", "target_scratch")
FIDELITY_BARS = (
    ("median drop <= 5%, other backend", "other_backend", FIDELITY_GROUPS, "median_drop", 0.05),
    ("median drop <= 5%, converged solver", "converged", FIDELITY_GROUPS, "median_drop", 0.05),
    ("worst drop <= 15%, other backend", "other_backend", FIDELITY_GROUPS, "worst_drop", 0.15),
    ("worst drop <= 15%, converged solver", "converged", FIDELITY_GROUPS, "worst_drop", 0.15),
    ("no best gait fails, other backend", "other_backend", FIDELITY_GROUPS, "failed_gaits", 0),
    ("no best gait fails, converged solver", "converged", FIDELITY_GROUPS, "failed_gaits", 0),
    ("at most 10% of unseen-terrain rollouts fail", "unseen_terrains", FIDELITY_GROUPS[1:], "failed_share", 0.10),
)


def _bar_measure(measure: str, rec: dict) -> tuple[float, str]:
    """A fidelity record's ``measure`` (:data:`FIDELITY_BARS`) and its text."""
    if measure == "failed_share":
        n, of = rec["failed_rollouts"], rec["rollouts"]
        return n / of, f"{n} of {of} ({100 * n / of:.1f}%)"
    if measure == "failed_gaits":
        return rec["failed_gaits"], f"{rec['failed_gaits']} of {len(rec['re'])} gaits"
    return rec[measure], f"{100 * rec[measure]:+.1f}%"


def fidelity_bars(fidelity: dict) -> list:
    """The fidelity issue's bars (:data:`FIDELITY_BARS`) on a fidelity section (``results.json``'s
    ``fidelity``, or a post-hoc look's): ``[(bar, {group: value text}, met)]``, ``met`` True where every group
    with the check passes, False where one fails, None where no group has the check. No simulation."""
    rows = []
    for bar, check, groups, measure, limit in FIDELITY_BARS:
        values = {g: _bar_measure(measure, fidelity[g][check]) for g in groups if check in (fidelity.get(g) or {})}
        rows.append((bar, {g: text for g, (_, text) in values.items()},
                     all(v <= limit for v, _ in values.values()) if values else None))
    return rows
