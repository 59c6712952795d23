"""What a finished run writes next to results.json: figures (Fig. 10-14), phases.md, videos."""

from __future__ import annotations

from pathlib import Path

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


def write_videos(experiment, evals: dict, out=None) -> dict:
    """Render each recorded video rollout (see :mod:`mjx_hexapod.render`) into ``out`` (default: the run
    folder); a machine without GL gets a reason."""
    from mjx_hexapod import robot
    from mjx_hexapod.render import render_video

    cfg = experiment.config
    out = experiment.out if out is None else Path(out)
    written = {}
    fps = 1.0 / (cfg.control.record_every * cfg.control.timestep)
    for name, (index, fit, roll) in evals.get("videos", {}).items():  # fit: the fitness reported for the gait
        task = roll.task
        fname = video_file(name, task.terrain)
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


def video_file(name: str, terrain: str) -> str:
    """The file name of a video (:func:`write_videos`)."""
    return f"best_{name}_{terrain}.mp4"


def videos_of_run(run_dir, out=None, every: bool = False) -> dict:
    """The videos of a finished run made without them (``experiment.video`` false, as on a GPU), or of every
    best gait (``every``): each gait's unperturbed rollout on native MuJoCo at the run's config, scored and
    rendered from its recorded states, as a run's own videos are (:func:`write_videos`). Reads the run
    folder, writes only into ``out`` (default ``RUN_DIR/videos``): the videos and ``videos.json``, which
    holds for each gait its reported fitness, the video rollout's fitness, whether and why it failed, and
    the replayed torso path's largest distance from the scored one (``replay_error_m``). Refuses, before
    simulating, to write over a file already there. Returns ``videos.json``'s content."""
    import json

    from mjx_hexapod import evaluation, pipeline
    from mjx_hexapod.store import RunFolderError, RunStore

    run_dir = Path(run_dir)
    results = run_dir / "results.json"
    if not results.is_file():
        raise RunFolderError(f"{run_dir}: no results.json (a finished run folder is needed)")
    groups = evaluation.results_groups(json.loads(results.read_text()))
    if not groups:
        raise RunFolderError(f"{results}: no best_gaits")
    experiment = pipeline.Experiment(RunStore.open(run_dir), "native", progress=False)
    out = run_dir / "videos" if out is None else Path(out)
    files = [video_file(n, experiment.task(groups[g][0], backend="native").terrain)
             for n, g, _ in evaluation.video_choice(groups, every)] + ["videos.json"]
    taken = [out / f for f in files if (out / f).exists()]
    if taken:
        raise RunFolderError(f"{taken[0]} exists: pass another output folder (--out) rather than write over it")
    out.mkdir(parents=True, exist_ok=True)
    written = write_videos(experiment, {"videos": evaluation.video_rollouts(experiment, groups, every)}, out)
    record = {"run": str(run_dir), "every": every, "videos": written}
    (out / "videos.json").write_text(json.dumps(record, indent=1))
    return record


def write_all(experiment, res: dict, evals: dict) -> None:
    """figures, phases.md and videos of a finished run; fills ``res["videos"]``; drops the numpy knowledge."""
    out, cfg = experiment.out, experiment.config
    knowledge = res.pop("_knowledge", None)
    if "target" in res and knowledge:
        (out / "phases.md").write_text(phases_markdown(knowledge))
    save_figures(figures(res, knowledge if "target" in res else None, cfg), out)
    if cfg.experiment.video:
        res["videos"] = write_videos(experiment, evals)
