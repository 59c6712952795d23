"""Command line of the experiment scripts: presets, one option per config field, validation first.

Every config field is an option ``--section.field VALUE`` (``--help`` lists
each with its meaning, unit and the preset's value); common ones have short
names (``--seeds``, ``--generations``, ``--families``, ``--backend``). All
values are validated before any work starts; a bad one exits with status 2
and names the field, the value and what is allowed, writing nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mjx_hexapod.config import (DEFAULT, TARGET_ONLY, Config, ConfigError, field_help, field_types, override,
                                tuplify)
from mjx_hexapod.store import RunFolderError

PRESETS = {
    # Table II and the paper's 1000 generations, 10 source trials, 5 seeds.
    "paper": {},
    # 20 seeds at the paper's evaluation budget (10 families x 100 generations = 10,000 offspring a run,
    # and with mgg.reevaluate 2,000 re-evaluations of parents), one source run per seed: with the paper's
    # 10 source trials the source task alone would be 8.6e9 physics steps at E = 4, 48 minutes at the
    # 3.0 M steps/s measured for flat ground on one H100 (docs/performance.md); with one trial the source is
    # 8.6e8 steps and the target (both conditions) 1.7e9. Measured on one H100 (2026-12-16, docs/performance.md):
    # the default condition in 1,075 s with compilation, evaluation and report, in three resumed calls.
    # On a GPU with warp-lang installed the study runs on MuJoCo Warp (control.mjx_impl "auto"): on one H200
    # the default condition took 549 s there, its gaits as faithful natively as the JAX implementation's
    # (docs/performance.md, "The study on MuJoCo Warp"), and on one H100 this preset as it is took 479 s in
    # one call ("The study preset on one H100"); --control.mjx_impl jax for the JAX one (as the
    # kept study in docs/data/gpu-study-full ran: a condition added to it needs that to share its tasks).
    "study": {"experiment.seeds": 20, "experiment.source_trials": 1, "mgg.families": 10,
              "experiment.generations": 100, "experiment.target_generations": 100, "experiment.block": 50,
              "experiment.checkpoint_every": 50, "control.mjx_impl": "auto"},
    # A few minutes on a 2-core CPU (native backend).
    "quick": {"experiment.seeds": 3, "experiment.source_trials": 2, "experiment.generations": 40,
              "experiment.target_generations": 40, "experiment.block": 10, "experiment.checkpoint_every": 10,
              "experiment.generalisation_terrains": 2, "experiment.fidelity_starts": 4,
              "control.episode_time": 3.0},
    # Seconds, for tests.
    "smoke": {"experiment.seeds": 2, "experiment.source_trials": 2, "experiment.generations": 4,
              "experiment.target_generations": 4, "experiment.block": 2, "experiment.checkpoint_every": 2,
              "experiment.generalisation_terrains": 1, "experiment.video": False, "experiment.fidelity": False,
              "experiment.fidelity_starts": 2, "experiment.fidelity_copies": 1, "experiment.validation_starts": 1,
              "experiment.validation_candidates": 2, "control.episode_time": 0.6, "control.settle_time": 0.2,
              "mgg.offspring": 4},
}
PRESET_NOTES = {"paper": "Table II, 1000 + 1000 generations, 5 seeds x 10 source trials",
                "study": "20 seeds at the paper's budget of offspring (10 families x 100 generations; "
                         "+20% parent re-evaluations with mgg.reevaluate), 1 source run per seed",
                "quick": "a few minutes on a 2-core CPU", "smoke": "seconds, for tests"}
SHORT = {"seeds": "experiment.seeds", "generations": "experiment.generations",
         "target-generations": "experiment.target_generations", "families": "mgg.families",
         "source-trials": "experiment.source_trials", "block": "experiment.block"}


def preset_config(name: str) -> Config:
    if name not in PRESETS:
        raise ConfigError(f"--preset={name!r} is not allowed: one of {sorted(PRESETS)}")
    return override(DEFAULT, PRESETS[name])


def _parse_value(text: str, kind: type):
    if kind is bool:
        low = text.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError("expected true or false")
    if kind is tuple:
        return json.loads(text)
    if kind is int:
        return int(text)
    if kind is float:
        return float(text)
    return text


def _escape(text: str) -> str:
    """argparse %-formats help strings: a literal ``%`` (as in "10-20%") must be doubled."""
    return text.replace("%", "%%")


def _presets_text() -> str:
    lines = ["presets (each sets only the fields listed; everything else is the paper's default):"]
    for name, fields in PRESETS.items():
        lines.append(f"  {name:<6} {PRESET_NOTES[name]}")
        for k, v in fields.items():
            lines.append(f"           {k} = {json.dumps(v)}")
    return "\n".join(lines)


def build_parser(description: str, preset_default: str = "paper", tasks=("source", "target")) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=_presets_text())
    p.add_argument("--preset", default=preset_default, help=f"one of {sorted(PRESETS)} (default {preset_default})")
    p.add_argument("--backend", default=None,
                   help="auto | mjx | native (default auto: MJX where JAX sees a GPU, the native simulator otherwise)")
    p.add_argument("--out", default=None, help="run folder (default: a new timestamped folder under runs/)")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    p.add_argument("--allow-version-change", action="store_true",
                   help="with --resume: continue although package versions differ")
    p.add_argument("--allow-config-change", action="store_true",
                   help="with --resume: ignore config options that differ from the run's stored config")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    helps = field_help()
    base = DEFAULT.to_dict()
    source_only = "target" not in tasks
    for short, full in SHORT.items():
        if source_only and full.startswith(TARGET_ONLY):
            continue
        p.add_argument(f"--{short}", dest=full, default=None, metavar="N", help=_escape(f"{helps[full]} (= --{full})"))
    groups = {}
    for key, kind in field_types().items():
        section, field = key.split(".")
        if key in SHORT.values() or (source_only and key.startswith(TARGET_ONLY)):
            continue
        if section not in groups:
            groups[section] = p.add_argument_group(f"{section} options")
        default = json.dumps(base[section][field])
        groups[section].add_argument(f"--{key}", dest=key, default=None, metavar=kind.__name__.upper(),
                                     help=_escape(f"{helps[key]}; default {default}"))
    return p


def given_options(args: argparse.Namespace) -> dict:
    """``{"section.field": value}`` of the config options given on the command line."""
    given = {}
    for key, kind in field_types().items():
        text = getattr(args, key, None)
        if text is None:
            continue
        try:
            given[key] = _parse_value(str(text), kind)
        except (ValueError, json.JSONDecodeError) as err:
            raise ConfigError(f"--{key}={text!r} is not a valid {kind.__name__}: {err}") from None
    return given


def config_from_args(args: argparse.Namespace) -> Config:
    """The preset with every given option applied, validated (raises ConfigError)."""
    given = given_options(args)
    if args.backend is not None:
        given["experiment.backend"] = args.backend
    return override(preset_config(args.preset), given)


def check_resume_options(args: argparse.Namespace, stored: Config) -> None:
    """Refuse config options that differ from a resumed run's config, naming them."""
    from mjx_hexapod.task import resolve_mjx_impl

    flat = {f"{s}.{k}": v for s, sec in stored.to_dict().items() for k, v in sec.items()}
    given = given_options(args)
    shown = {k: repr(v) for k, v in given.items()}
    if given.get("control.mjx_impl") == "auto":  # compared as what "auto" chooses here
        given["control.mjx_impl"] = resolve_mjx_impl(override(stored, {"control.mjx_impl": "auto"})).control.mjx_impl
        shown["control.mjx_impl"] = f"'auto' (here {given['control.mjx_impl']!r})"
    differ = [k for k, v in given.items() if flat[k] != tuplify(v)]
    if differ and not args.allow_config_change:
        named = ", ".join(f"{k}: run {flat[k]!r} vs given {shown[k]}" for k in differ)
        raise RunFolderError(f"--resume {args.resume}: the run folder was made with another config ({named}); "
                             "a resumed run keeps its stored config (pass --allow-config-change to ignore "
                             "these options and continue with the stored config)")


def backend_note(requested: str, resolved: str) -> str | None:
    """A line explaining the backend choice, or a warning where it will be slow."""
    from mjx_hexapod.task import gpu_visible

    gpu = gpu_visible()
    if requested == "auto":
        return ("backend auto: JAX sees a GPU, so MJX (batched rollouts on the GPU)" if gpu else
                "backend auto: no GPU visible to JAX, so the native MuJoCo simulator (several times faster than "
                "MJX on a CPU)")
    if resolved == "mjx" and not gpu:
        return ("warning: --backend mjx without a GPU: MJX on a CPU runs several times slower than the native "
                "simulator (docs/performance.md); --backend native or auto is faster here")
    return None


def add_process_options(p: argparse.ArgumentParser) -> None:
    """``--coordinator-address``, ``--num-processes``, ``--process-id``: one run over several processes."""
    g = p.add_argument_group("several processes (hosts): the same command on each, the runs split over "
                             "every process's devices (mjx backend); process 0 writes the report")
    g.add_argument("--coordinator-address", default=None, metavar="HOST:PORT",
                   help="address of process 0, which every process reaches (jax.distributed.initialize)")
    g.add_argument("--num-processes", type=int, default=1, metavar="N", help="processes in the run (default 1)")
    g.add_argument("--process-id", type=int, default=0, metavar="K",
                   help="this process, 0..N-1; process K > 0 keeps its config and metrics in the folder "
                        "--out (or --resume) with '-processK' added (the checkpoints are process 0's)")


def start_processes(args: argparse.Namespace, config: Config | None = None, tasks=("source", "target")):
    """Join the distributed runtime where ``--num-processes`` > 1 (before any JAX work); the run folder of
    this process (``None``: the default one, single process). A new run's ``config`` is checked first
    (backend, runs split evenly), so a refused run never waits for the other processes. Raises
    :class:`ConfigError` or :class:`RunFolderError` naming the option."""
    n, k = args.num_processes, args.process_id
    if n < 1:
        raise ConfigError(f"--num-processes={n} is not allowed: at least 1")
    if n == 1:
        if k != 0 or args.coordinator_address:
            raise ConfigError("--process-id and --coordinator-address need --num-processes 2 or more")
        return None
    if not 0 <= k < n:
        raise ConfigError(f"--process-id={k} is not allowed with --num-processes={n}: 0..{n - 1}")
    if not args.coordinator_address or ":" not in args.coordinator_address:
        raise ConfigError(f"--coordinator-address={args.coordinator_address!r}: with --num-processes={n}, "
                          "HOST:PORT of process 0 is needed")
    folder = args.resume or args.out
    if not folder:
        raise ConfigError(f"--num-processes={n}: give --out (or --resume), the same on every process")
    from mjx_hexapod import parallel, pipeline

    if config is not None:
        pipeline.check_processes(config, config.experiment.backend, tasks, n=n)
    print(f"process {k} of {n}: waiting up to {parallel.JOIN_TIMEOUT_S} s for all {n} processes to join at "
          f"{args.coordinator_address} (the same command with --process-id 0..{n - 1}, one on each host)",
          file=sys.stderr, flush=True)
    parallel.initialize(args.coordinator_address, n, k)
    return parallel.process_folder(folder)


def fail(message: str, status: int = 2):
    print(f"error: {message}", file=sys.stderr)
    sys.exit(status)


def main(argv=None, description: str = "", tasks=("source", "target"), preset_default: str = "paper") -> int:
    """Entry point of experiments/transfer.py and experiments/source.py."""
    parser = build_parser(description, preset_default, tasks)
    add_process_options(parser)
    args = parser.parse_args(argv)
    from mjx_hexapod import analysis, pipeline, store

    try:
        config = None if args.resume else config_from_args(args)
        folder = start_processes(args, config, tasks)
        if args.resume:
            resume = folder or args.resume
            stored = store.RunStore.open(resume).config
            check_resume_options(args, stored)
            exp = pipeline.Experiment.resume(resume, backend=args.backend,
                                             allow_version_change=args.allow_version_change,
                                             progress=not args.no_progress)
            requested = stored.experiment.backend
        else:
            out = folder or (Path(args.out) if args.out else pipeline.default_out())
            store.check_new_folder(out)
            exp = pipeline.Experiment.create(out, config, config.experiment.backend, progress=not args.no_progress,
                                             tasks=tasks)
            requested = config.experiment.backend
    except (ConfigError, RunFolderError) as err:
        fail(str(err))
    note = backend_note(requested, exp.backend)
    if note:
        print(note, file=sys.stderr, flush=True)
    print(f"run folder: {exp.out}  backend: {exp.backend}", flush=True)
    try:
        res = exp.execute()
    except pipeline.Interrupted as err:
        print(str(err), file=sys.stderr, flush=True)
        return 130
    if res is None:  # a process other than 0: its runs are evolved; the checkpoints and the report are process 0's
        print(f"process {args.process_id}: evolution done (its config and metrics in {exp.out}); the checkpoints "
              "and the report are process 0's", flush=True)
        return 0
    print(analysis.summary_table(res))
    if "target" not in exp.tasks:
        best = [b[-1] for b in res["source"]["trials_best"] for b in b]
        print("final best fitness per run: " + ", ".join(f"{x:.3f}" for x in best))
    print(f"results: {exp.out / 'results.json'}")
    return 0
