"""The paper-sized experiment timed per stage, with GPU utilisation: JSON out.

    python benchmarks/protocol.py --out runs/protocol --json runs/protocol.json            # paper-sized, K = 10
    python benchmarks/protocol.py --families 1 --generations 20 ...   # any experiment options (a --preset: its sizes)

Runs ``experiments/transfer.py``'s experiment in this process (default:
``--preset paper --seeds 5 --families 10 --generations 100
--target-generations 100 --experiment.video false``, the figure of the
speed issue; with a ``--preset`` given, that preset's sizes and no video)
and reports wall time per stage (start-up, source and target
initial evaluation and first chunk, i.e. compilation, steady generations,
transfer, evaluation of the best gaits, report), physics steps per second
of the steady chunks, and GPU utilisation sampled every 0.2 s by
``nvidia-smi`` over the whole run and per stage. ``--repeat`` runs the same
experiment shape again for a few generations in a fresh process, to
measure what a repeated or resumed run pays for compilation with the
persistent compilation cache. ``--stop-after S`` asks the run to stop S
seconds in (it finishes its chunk and saves a checkpoint): the JSON then
has the stages done so far and ``stopped`` (where it stopped), so that a run
longer than a time limit, the native one, still leaves its figures; a
SIGINT does the same (a second one stops at once), and a ``timeout``
that kills the process leaves none.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

T_START = time.time()

import mjx_hexapod  # noqa: E402,F401  (CPU hang guard before jax)

DEFAULT_ARGS = ["--preset", "paper", "--seeds", "5", "--families", "10", "--generations", "100",
                "--target-generations", "100", "--experiment.video", "false"]


def default_args(rest: list) -> list:
    """The paper-sized run's options (``DEFAULT_ARGS``) before the user's, which override them; where the user
    names a preset, only ``--experiment.video false``: the preset's own sizes then hold (before, a
    ``--preset smoke`` kept the paper-sized run's 5 seeds, 10 families and 100 + 100 generations unless
    each was given again)."""
    if any(r == "--preset" or r.startswith("--preset=") for r in rest):
        return ["--experiment.video", "false"]
    return DEFAULT_ARGS


class GpuSampler(threading.Thread):
    """``(time, utilisation %)`` every ``period`` s from nvidia-smi (nothing where there is none)."""

    def __init__(self, period=0.2):
        super().__init__(daemon=True)
        self.samples, self.period, self._stop = [], period, threading.Event()

    def run(self):
        if shutil.which("nvidia-smi") is None:
            return
        while not self._stop.is_set():
            try:
                out = subprocess.run(["nvidia-smi", "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits"],
                                     capture_output=True, text=True, timeout=5).stdout.split()
                self.samples.append((time.time(), float(out[0])))
            except (OSError, subprocess.SubprocessError, ValueError, IndexError):
                pass
            self._stop.wait(self.period)

    def stop(self):
        self._stop.set()

    def busy(self, t0=None, t1=None, threshold=1.0):
        s = [(t, u) for t, u in self.samples if (t0 is None or t >= t0) and (t1 is None or t <= t1)]
        if not s:
            return None
        return {"samples": len(s), "busy_share": sum(u >= threshold for _, u in s) / len(s),
                "mean_utilisation": sum(u for _, u in s) / len(s)}


def evaluation_parts(timings: dict) -> dict:
    """The evaluation stage as the run's ``results.json`` times it (validation, initial check, each fidelity
    look), and speed target 6's figure: the unseen-terrain evaluation, figures and report together
    (``unseen_terrains_and_report_s``; None where either was not timed)."""
    parts = {k: v for k, v in timings.items() if k in ("validation_s", "initial_check_s") or k.startswith("fidelity_")}
    unseen, report = timings.get("fidelity_unseen_terrains_s"), timings.get("report_s")
    both = None if unseen is None or report is None else round(unseen + report, 3)
    return {**parts, "unseen_terrains_and_report_s": both}


def stages(exp, t_begin, t_end, sampler):
    """Per-stage wall times from the experiment's chunk log and timings."""
    from mjx_hexapod import evolution, pipeline

    chunks = exp.chunk_log
    cfg = exp.config
    out = {}
    for task in ("source", "target"):
        cs = [c for c in chunks if c["task"] == task]
        if not cs:
            continue
        first, rest = cs[0], cs[1:]
        steady = sum(c["seconds"] for c in rest)
        gens = sum(c["generations"] for c in rest)
        # evaluations of a generation: every family's children and its re-evaluated parents
        rollouts = pipeline.n_runs(task, cfg) * evolution.make_strategy(cfg).num_children * cfg.fitness.samples
        out[task] = {"init_s": exp.timings.get(f"{task}_init_s"), "first_chunk_s": first["seconds"],
                     "first_chunk_generations": first["generations"], "steady_s": round(steady, 3),
                     "steady_generations": gens, "seconds_per_generation": steady / gens if gens else None,
                     "steps_per_s": rollouts * cfg.total_steps * gens / steady if steady else None,
                     "task_s": exp.timings.get(f"{task}_s")}
    out["transfer_s"] = exp.timings.get("transfer_s")
    out["warp_preload_s"] = exp.timings.get("warp_preload_s")  # MuJoCo Warp's step modules (in the source's init)
    out["evaluation_s"] = exp.timings.get("evaluation_s")
    out["report_s"] = exp.timings.get("report_s")
    out["evaluation_parts"] = evaluation_parts(exp.timings)
    out["experiment_total_s"] = exp.timings.get("total_s")
    out["process_wall_s"] = round(t_end - T_START, 2)
    out["startup_s"] = round(t_begin - T_START, 2)
    out["gpu"] = sampler.busy(T_START, t_end)
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/protocol"))
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--repeat", type=int, default=0, metavar="GENS",
                   help="afterwards, time a fresh process running the same shapes for GENS generations per task")
    p.add_argument("--stop-after", type=float, default=None, metavar="S",
                   help="ask the run to stop S s after the start, after its current chunk (the JSON says where)")
    a, rest = p.parse_known_args()
    if a.stop_after is not None and a.stop_after < 0:
        p.error(f"--stop-after must be >= 0 seconds, not {a.stop_after}")
    sampler = GpuSampler()
    sampler.start()
    from mjx_hexapod import cli, pipeline

    given = default_args(rest) + rest
    args = cli.build_parser("protocol").parse_args(given)
    config = cli.config_from_args(args)
    if a.out.exists():
        shutil.rmtree(a.out)
    t_begin = time.time()
    exp = pipeline.Experiment.create(a.out, config, config.experiment.backend, progress=False)
    timer = None
    if a.stop_after is not None:
        timer = threading.Timer(max(a.stop_after - (time.time() - T_START), 0.0), exp.request_stop)
        timer.daemon = True
        timer.start()
    stopped = None
    try:
        # a SIGINT (gpu_suite.sh's `timeout -s INT`) stops the run as --stop-after does, after its chunk: left to
        # raise KeyboardInterrupt, it landed inside a MuJoCo Warp callback on an H200 (2026-12-24), which
        # then aborted the process ("free(): invalid size") and left no JSON
        res = exp.execute(handle_sigint=True)
    except pipeline.Interrupted as e:  # --stop-after: the stages done so far
        res, stopped = {}, e.stopped
    finally:
        if timer is not None:
            timer.cancel()
    t_end = time.time()
    sampler.stop()
    report = {"device": str(__import__("jax").devices()[0]), "args": given, "stages": stages(exp, t_begin, t_end, sampler),
              "fidelity": res.get("fidelity", {}).get("overall"), "stopped": stopped, "gpu_samples": sampler.samples}
    if a.repeat and stopped is None:
        env = dict(os.environ)
        t0 = time.time()
        sub = subprocess.run([sys.executable, __file__, "--out", str(a.out) + "-repeat", "--json", str(a.out) + "-repeat.json",
                              *rest, "--generations", str(a.repeat), "--target-generations", str(a.repeat),
                              "--experiment.fidelity", "false", "--experiment.generalisation_terrains", "0"],
                             capture_output=True, text=True, env=env)
        rep = json.loads(Path(str(a.out) + "-repeat.json").read_text()) if sub.returncode == 0 else {"error": sub.stderr[-2000:]}
        report["repeat"] = {"wall_s": round(time.time() - t0, 2), "stages": rep.get("stages"), "error": rep.get("error")}
    text = json.dumps(report, indent=1)
    if a.json:
        a.json.write_text(text)
    summary = {k: v for k, v in report.items() if k != "gpu_samples"}
    print(json.dumps(summary, indent=1), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
