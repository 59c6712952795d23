"""What a finished run writes: results.json content, figures, phases.md, videos, summary table."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import features as feat
from mjx_hexapod import metrics, viz
from mjx_hexapod.evaluate import evaluate


def _per_seed(x, seeds: int, trials: int):
    """Source curves ``[G+1, seeds*trials]`` to ``[seeds][G+1]`` (mean over a seed's trials)."""
    return np.asarray(x, float).T.reshape(seeds, trials, -1).mean(1)


def gait_knowledge(chromosome, config) -> dict:
    """Foot paths, motion vectors, phases and phase groups of one gait (numpy)."""
    paths = np.asarray(feat.foot_paths(chromosome, config))
    mean, c = feat.harmonics(jnp.asarray(paths))
    phases = np.asarray(feat.leg_phases(c))
    return {"paths": paths, "mean": np.asarray(mean), "motion_vectors": np.asarray(feat.motion_vectors(c)),
            "phases": phases, "groups": feat.phase_groups(phases, config.transfer.phase_tolerance_deg)}


def phases_markdown(knowledge_per_seed) -> str:
    lines = ["# Phase classification of the legs (Table III)", "",
             "Best source gait of each seed; phase = cycle fraction at which the foot is highest.", ""]
    header = "| seed | " + " | ".join(f"Leg{i + 1}" for i in range(6)) + " |"
    lines += [header, "|" + "---|" * 7]
    for s, k in enumerate(knowledge_per_seed):
        cells = [f"phase{g} ({p:.2f})" for g, p in zip(k["groups"], k["phases"])]
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def results(run) -> dict:
    """Assemble results.json for a finished :class:`~mjx_hexapod.runner.Run`, writing figures and videos."""
    cfg, out = run.config, run.out
    e = cfg.experiment
    seeds, trials = e.seeds, e.source_trials
    hs, ht = run.history["source"], run.history["target"]
    src_best = _per_seed(hs["best"], seeds, trials)
    src_mean = _per_seed(hs["mean"], seeds, trials)
    tb, sb = ht["best"].T[:seeds], ht["best"].T[seeds:]
    tm, sm = ht["mean"].T[:seeds], ht["mean"].T[seeds:]
    evals_target = ht["evaluations"][:, 0].tolist()
    m = metrics.transfer_metrics(tb, sb, evals_target, cfg.fitness.worst, e.threshold_frac)

    best_src = run.best_of("source")
    src_fit = np.asarray(run.states["source"].fitness).max(-1).reshape(seeds, trials)
    best_trial = src_fit.argmax(1)
    seed_best_src = jax.tree.map(lambda x: x.reshape((seeds, trials) + x.shape[1:])[np.arange(seeds), best_trial],
                                 best_src)
    knowledge = [gait_knowledge(seed_best_src[s], cfg) for s in range(seeds)]
    best_tgt = run.best_of("target")

    generalisation = {}
    if e.generalisation_terrains > 0:
        terrain_seeds = [e.terrain_seed + 1 + i for i in range(e.generalisation_terrains)]
        rows = []
        for ts in terrain_seeds:
            f = evaluate(best_tgt, "rough", ts, run.backend, cfg)
            rows.append(np.asarray(f.total))
        g = np.stack(rows, 1)  # [2*seeds, terrains]
        generalisation = {
            "terrain_seeds": terrain_seeds,
            "transfer": g[:seeds].tolist(), "scratch": g[seeds:].tolist(),
            "transfer_mean": float(g[:seeds].mean()), "scratch_mean": float(g[seeds:].mean()),
            "trained_terrain": {"transfer": tb[:, -1].tolist(), "scratch": sb[:, -1].tolist()},
            "test": metrics.paired_test(g[:seeds].mean(1), g[seeds:].mean(1)),
        }

    res = {
        "backend": run.backend,
        "evaluations": hs["evaluations"][:, 0].tolist(),
        "source": {
            "best": src_best.tolist(), "mean": src_mean.tolist(),
            "trials_best": np.asarray(hs["best"]).T.reshape(seeds, trials, -1).tolist(),
            "posture_counts": np.asarray(hs["posture_counts"]).transpose(1, 0, 2).reshape(
                seeds, trials, -1, hs["posture_counts"].shape[-1]).sum(1).tolist(),
            "evaluations": hs["evaluations"][:, 0].tolist(),
            "failed": int(hs["failed"][-1].sum()),
            "phases": [k["phases"].tolist() for k in knowledge],
            "phase_groups": [k["groups"].tolist() for k in knowledge],
        },
        "target": {
            "transfer": {"best": tb.tolist(), "mean": tm.tolist()},
            "scratch": {"best": sb.tolist(), "mean": sm.tolist()},
            "evaluations": evals_target,
            "failed": int(ht["failed"][-1].sum()),
        },
        "metrics": m,
        "verdict": metrics.verdict(m),
        "generalisation": generalisation,
        "best_gaits": {
            "source": {"postures": np.asarray(seed_best_src.postures).tolist(),
                       "length": np.asarray(seed_best_src.length).tolist()},
            "target_transfer": {"postures": np.asarray(best_tgt.postures[:seeds]).tolist(),
                                "length": np.asarray(best_tgt.length[:seeds]).tolist()},
            "target_scratch": {"postures": np.asarray(best_tgt.postures[seeds:]).tolist(),
                               "length": np.asarray(best_tgt.length[seeds:]).tolist()},
        },
    }
    (out / "phases.md").write_text(phases_markdown(knowledge))
    write_figures(res, knowledge, out, cfg)
    if e.video:
        res["videos"] = write_videos(run, seed_best_src, best_tgt, src_fit, np.asarray(ht["best"][-1]))
    return res


def save_figures(figs: dict, out) -> list[str]:
    """Write ``{file name: Figure}`` as PNG into ``out`` and close them."""
    plt = viz._plt()
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
    return list(figs)


def write_figures(res: dict, knowledge, out, cfg) -> list[str]:
    s = res["source"]
    g = cfg.mgg
    counts = np.asarray(s["posture_counts"])  # [seeds, G+1, K]
    best_seed = int(np.argmax([b[-1] for b in s["best"]]))
    k = knowledge[best_seed]
    t = res["target"]
    figs = {
        "fig10_source_fitness.png": viz.fitness_figure(s["best"], s["mean"]),
        "fig11_posture_counts.png": viz.posture_count_figure(counts, g.min_postures),
        "fig12_foot_paths.png": viz.foot_path_figure(k["paths"]),
        "fig13_motion_vectors.png": viz.motion_vector_figure(k["mean"], k["motion_vectors"], k["phases"]),
        "fig14_target_transfer.png": viz.transfer_figure(t["transfer"]["best"], t["transfer"]["mean"],
                                                         t["scratch"]["best"], t["scratch"]["mean"]),
    }
    return save_figures(figs, out)


def write_videos(run, seed_best_src, best_tgt, src_fit, tgt_best_final) -> dict:
    cfg, out = run.config, run.out
    seeds = cfg.experiment.seeds
    s = int(np.argmax(src_fit.max(1)))
    t = int(np.argmax(tgt_best_final))
    written = {}
    try:
        src = viz.render_gait(seed_best_src[s], "flat", 0, cfg)
        written["source"] = viz.write_video(src, out / "best_source_flat.mp4")
        tgt = viz.render_gait(best_tgt[t], "rough", cfg.experiment.terrain_seed, cfg)
        cond = "transfer" if t < seeds else "scratch"
        written["target"] = viz.write_video(tgt, out / f"best_target_rough_{cond}.mp4")
    except Exception as err:  # noqa: BLE001 - a machine without GL must still get its results
        written["error"] = f"video not rendered: {type(err).__name__}: {err}"
    return written


def source_results(run) -> dict:
    """results.json of a source-only run (experiments/source.py): per-run curves, Fig. 10 and 11."""
    cfg, out = run.config, run.out
    hs = run.history["source"]
    best = run.best_of("source")
    res = {
        "backend": run.backend,
        "evaluations": hs["evaluations"][:, 0].tolist(),
        "source": {
            "best": np.asarray(hs["best"]).T.tolist(),
            "mean": np.asarray(hs["mean"]).T.tolist(),
            "posture_counts": np.asarray(hs["posture_counts"]).transpose(1, 0, 2).tolist(),
            "failed": int(hs["failed"][-1].sum()),
            "best_gaits": {"postures": np.asarray(best.postures).tolist(), "length": np.asarray(best.length).tolist()},
        },
        "config": cfg.to_dict(),
    }
    save_figures({
        "fig10_source_fitness.png": viz.fitness_figure(res["source"]["best"], res["source"]["mean"]),
        "fig11_posture_counts.png": viz.posture_count_figure(res["source"]["posture_counts"], cfg.mgg.min_postures),
    }, out)
    return res


def summary_table(res: dict) -> str:
    m = res["metrics"]
    v = res["verdict"]
    rows = [("jumpstart", "fitness"), ("time_to_threshold", "evaluations saved"),
            ("asymptotic", "fitness"), ("area_ratio", "ratio")]
    lines = [f"{'metric':<18} {'mean':>10} {'95% CI':>24} {'p (Wilcoxon)':>13}  transfer helped?",
             "-" * 84]
    for key, unit in rows:
        x = m[key]
        helped = "yes" if v[key]["favours_transfer"] and v[key]["significant"] else (
            "tends to (n.s.)" if v[key]["favours_transfer"] else "no")
        ci = f"[{x['ci95'][0]:.3f}, {x['ci95'][1]:.3f}]"
        lines.append(f"{key:<18} {x['mean']:>10.3f} {ci:>24} {x['p_value']:>13.3g}  {helped}  ({unit})")
    lines.append(f"threshold: f >= {m['threshold']:.3f}")
    g = res.get("generalisation") or {}
    if g:
        lines.append(f"generalisation to {len(g['terrain_seeds'])} unseen terrains: transfer {g['transfer_mean']:.3f}, "
                     f"scratch {g['scratch_mean']:.3f} (p = {g['test']['p_value']:.3g})")
    return "\n".join(lines)
