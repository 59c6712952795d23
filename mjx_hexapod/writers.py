"""What a finished run writes next to results.json: figures (Fig. 10-14), phases.md, videos."""

from __future__ import annotations

import numpy as np

from mjx_hexapod import viz


def phases_markdown(knowledge_per_seed) -> str:
    lines = ["# Phase classification of the legs (Table III)", "",
             "Best source gait of each seed; phase = cycle fraction at which the foot is highest.", ""]
    header = "| seed | " + " | ".join(f"Leg{i + 1}" for i in range(6)) + " |"
    lines += [header, "|" + "---|" * 7]
    for s, k in enumerate(knowledge_per_seed):
        cells = [f"phase{g} ({p:.2f})" for g, p in zip(k["groups"], k["phases"])]
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def save_figures(figs: dict, out) -> list[str]:
    """Write ``{file name: Figure}`` as PNG into ``out`` and close them."""
    plt = viz._plt()
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
    return list(figs)


def figures(res: dict, knowledge, config) -> dict:
    """``{file name: Figure}`` of a results dict (Fig. 10 and 11; with a target task also 12-14)."""
    s = res["source"]
    counts = np.asarray(s["posture_counts"])  # [seeds, G+1, K]
    figs = {
        "fig10_source_fitness.png": viz.fitness_figure(s["best"], s["mean"]),
        "fig11_posture_counts.png": viz.posture_count_figure(counts, config.mgg.min_postures),
    }
    if knowledge:
        best_seed = int(np.argmax([b[-1] for b in s["best"]]))
        k = knowledge[best_seed]
        figs["fig12_foot_paths.png"] = viz.foot_path_figure(
            k["paths"], title=f"Foot paths over one cycle (Fig. 12), best source gait of seed {best_seed}")
        figs["fig13_motion_vectors.png"] = viz.motion_vector_figure(
            k["mean"], k["motion_vectors"], k["phases"],
            title=f"Motion vectors of the feet (Fig. 13), seed {best_seed}")
    if "target" in res:
        t = res["target"]
        figs["fig14_target_transfer.png"] = viz.transfer_figure(
            t["transfer"]["best"], t["transfer"]["mean"], t["scratch"]["best"], t["scratch"]["mean"],
            evaluations=t["evaluations"])
    return figs


def write_videos(experiment, evals: dict) -> dict:
    """Render each recorded video rollout (see :mod:`mjx_hexapod.render`); a machine without GL gets a reason."""
    from mjx_hexapod import robot
    from mjx_hexapod.render import render_video

    cfg, out = experiment.config, experiment.out
    written = {}
    fps = 1.0 / (cfg.control.record_every * cfg.control.timestep)
    for name, (index, fit, roll) in evals.get("videos", {}).items():  # fit: the fitness reported for the gait
        task = roll.task
        fname = f"best_{name}_{task.terrain}.mp4"
        xml = robot.mjcf(task.terrain, task.seed, task.config)
        r = render_video(xml, roll.qpos, out / fname, fps)
        entry = {"seed": int(index), "fitness": float(fit), "video_fitness": roll.fitness, "failed": roll.failed,
                 "causes": roll.causes, "path": r["path"], "gl": r["gl"]}
        if r["path"] is None:
            entry["reason"] = r["reason"]
            experiment.log(f"{name}: {r['reason']}")
        else:
            entry["replay_error_m"] = float(np.max(np.abs(r["replayed_body_pos"] - roll.body_pos)))
        written[name] = entry
    return written


def write_all(experiment, res: dict, evals: dict) -> None:
    """figures, phases.md and videos of a finished run; fills ``res["videos"]``; drops the numpy knowledge."""
    out, cfg = experiment.out, experiment.config
    knowledge = res.pop("_knowledge", None)
    if "target" in res and knowledge:
        (out / "phases.md").write_text(phases_markdown(knowledge))
    save_figures(figures(res, knowledge if "target" in res else None, cfg), out)
    if cfg.experiment.video:
        res["videos"] = write_videos(experiment, evals)
