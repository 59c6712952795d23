"""The study: the paper's question over many seeds, with ablations, and the report that answers it.

A *condition* is one experiment (source, transfer, target, evaluation) with
some config fields changed; :data:`CONDITIONS` names the ablations of the
issue that asks for them, each one flag:

===================  =========================================================
``default``          this package's defaults (the paper's protocol)
``cycle_timing``     ``control.timing=cycle``: every cycle lasts the same time
``shifted``          ``mgg.roulette=shifted`` instead of fitness-proportional
``resample``         ``mgg.replacement=resample`` instead of exchange
``share0``           ``transfer.n_transfer=0`` (5, 20 of 20: ``share5``, ``share20``)
``vectors``          ``transfer.knowledge=vectors``: motion vectors and phase classes only
``tripod``           ``transfer.source=tripod``: the hand-made tripod as knowledge
``angle``            ``mgg.angle_rate=0.1``: a Gaussian change of one posture's angles
``accumulate``       ``mgg.accumulate=true``: a parent's fitness the mean of all its evaluations
``iter2_torque3.0``  the physics of the defaults until 2026-12-22: 2 solver and 6 line-search iterations, 3.0 N m
``torque1.5``        ``iter2_torque3.0`` with ``robot.max_torque=1.5``: servos half as strong
``iter4``            ``iter2_torque3.0`` with 4 and 8 iterations: a converged solve at the old torque
``iter4_torque1.0``  4 and 8 iterations, ``robot.max_torque=1.0``: the defaults' physics since 2026-12-22
                     (at JAX's default matrix-product precision, as its kept runs; the defaults: float32)
``samples2``         ``iter4_torque1.0`` with ``fitness.samples=2``: half the rollouts a gait
===================  =========================================================

:func:`run_study` runs the chosen conditions one after another into one
folder (``<out>/<condition>/`` each, resumable), and :func:`results_markdown`
turns study folders (or any run folders) into ``docs/results.md``: the
paper's claims beside ours with intervals, effect sizes and Holm-corrected
p-values, every ablation, figures.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mjx_hexapod import metrics
from mjx_hexapod.analysis import SECOND_LOOK, SECOND_LOOK_GROUPS, second_look_rows
from mjx_hexapod.config import Config, override

# the physics of the defaults until 2026-12-22 (the 20-seed GPU study's ``default`` ran with it); the physics
# conditions below name every field they set, so each means the same whatever the defaults
_ITER2_TORQUE3 = {"control.solver_iterations": 2, "control.ls_iterations": 6, "robot.max_torque": 3.0,
                  "control.matmul_precision": "default"}  # and JAX's matmul precision (TF32 on its GPUs)
_ITER4 = {"control.solver_iterations": 4, "control.ls_iterations": 8}
# the defaults' physics since 2026-12-22, with the matrix-product precision its 20-seed runs had: JAX's
# default (TF32 on the GPU), where the defaults have been float32 since 2026-12-23; on a CPU the same numbers
_ITER4_TORQUE1 = {**_ITER4, "robot.max_torque": 1.0, "control.matmul_precision": "default"}

CONDITIONS = {
    "default": {},
    "cycle_timing": {"control.timing": "cycle"},
    "shifted": {"mgg.roulette": "shifted"},
    "resample": {"mgg.replacement": "resample"},
    "share0": {"transfer.n_transfer": 0},
    "share5": {"transfer.n_transfer": 5},
    "share20": {"transfer.n_transfer": 20},
    "vectors": {"transfer.knowledge": "vectors"},
    "tripod": {"transfer.source": "tripod"},
    "angle": {"mgg.angle_rate": 0.1},
    "accumulate": {"mgg.accumulate": True},  # not the issue's: the fall-rate lever of docs/design.md
    # not the issue's: the physics levers of docs/design.md ("How they fall", "On enough rollouts", "4 iterations
    # and a third"); the last is the defaults' physics since 2026-12-22, the first the one before
    "iter2_torque3.0": _ITER2_TORQUE3,
    "torque1.5": {**_ITER2_TORQUE3, "robot.max_torque": 1.5},
    "iter4": {**_ITER2_TORQUE3, **_ITER4},
    "iter4_torque1.0": _ITER4_TORQUE1,
    # not the issue's: what E = 2 instead of 4 costs in falls and fitness at the defaults' physics, for about 0.6x
    # the GPU time of a generation (docs/design.md, "E at the new physics")
    "samples2": {**_ITER4_TORQUE1, "fitness.samples": 2},
}


def condition_config(base: Config, name: str) -> Config:
    if name not in CONDITIONS:
        raise ValueError(f"condition {name!r} is not known: one of {sorted(CONDITIONS)}")
    return override(base, CONDITIONS[name])


def source_donor(out, cfg: Config, backend: str, index: dict) -> str | None:
    """The finished condition of study folder ``out`` whose source task is ``cfg``'s (configs differing only
    in ``config.TARGET_ONLY``, same backend), or None."""
    from mjx_hexapod.config import source_differences
    from mjx_hexapod.store import RunStore

    for name, meta in index["conditions"].items():
        folder = Path(out) / meta["folder"]
        if not meta.get("finished") or not (folder / "results.json").exists():
            continue
        donor = RunStore.open(folder)
        if donor.meta.get("backend") == backend and not source_differences(cfg, donor.config):
            return name
    return None


def run_study(out, base: Config, conditions, backend: str = "auto", progress: bool = True, log=print,
              share_source: bool = True, share_scratch: bool = True) -> dict:
    """Run (or resume) every condition into ``out/<condition>``; writes and returns ``out/study.json``.

    ``share_source``: a condition that differs from a finished one only in target-task fields
    (``config.TARGET_ONLY``: ``share0``, ``share5``, ``share20``, ``vectors``, ``tripod`` against
    ``default``) takes over that condition's source task instead of evolving the same one again; its
    entry in study.json names the donor (``source_from``).

    ``share_scratch`` (with ``share_source``): a condition that differs from the donor only in the transfer
    (``config.TRANSFER_ONLY``: all five above) takes over its target task's scratch runs too, which it would
    evolve again from the same keys, and evolves only its transfer runs (``scratch_from`` in study.json).

    With several processes (:func:`mjx_hexapod.parallel.initialize`; ``out`` is this process's folder,
    :func:`mjx_hexapod.parallel.process_folder`): process 0 decides for every condition whether it is done,
    continued or new and which donor it takes over, and the others follow (their folders hold configs and
    metrics rows only, the checkpoints and reports are process 0's); only process 0 writes study.json."""
    from mjx_hexapod import parallel, pipeline
    from mjx_hexapod.config import scratch_differences
    from mjx_hexapod.store import RunFolderError, RunStore, check_new_folder
    from mjx_hexapod.task import mjx_impl_note, resolve_backend, resolve_mjx_impl

    backend = resolve_backend(backend)
    # control.mjx_impl "auto" (the study preset's) resolved once, so that every condition's config, and the
    # donor comparisons between them, name the implementation that runs
    requested, base = base, resolve_mjx_impl(base)
    primary = parallel.is_primary()
    note = mjx_impl_note(requested, base)
    if note and primary:
        log(note)
    names = list(CONDITIONS)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    index_path = out / "study.json"
    index = json.loads(index_path.read_text()) if primary and index_path.exists() else {"conditions": {}}
    for name in conditions:
        cfg = condition_config(base, name)
        folder = out / name
        entry = index["conditions"].get(name, {})
        segments = list(entry.get("segments_s", []))
        t0 = time.time()
        ran = True
        # the plan: 0 done, 1 continue, 2 new; the donor (index in CONDITIONS, -1: none); its scratch runs too
        plan, donor, scratch = 2, None, False
        if primary:
            if (folder / "results.json").exists():
                plan = 0
            elif (folder / "config.json").exists():
                plan = 1
            else:
                donor = source_donor(out, cfg, backend, index) if share_source else None
                scratch = bool(donor) and share_scratch and \
                    not scratch_differences(cfg, RunStore.open(out / index["conditions"][donor]["folder"]).config)
        plan, d, scratch = (int(x) for x in parallel.from_primary(
            np.asarray([plan, names.index(donor) if donor else -1, scratch])))
        donor = names[d] if d >= 0 else None
        # what this process has must fit the plan in every process, or all stop before any work
        unfit = not primary and (plan == 1 and not (folder / "config.json").exists() or plan == 2 and folder.exists())
        if parallel.any_process(unfit):
            raise RunFolderError(f"{name}: process 0 {'continues its run' if plan == 1 else 'starts it anew'}, but "
                                 f"a process other than 0 {'has no run' if plan == 1 else 'has a run already'} in "
                                 f"its folder {name}/ beside --out with '-processK' added; run every process "
                                 "on the folders of one study")
        try:
            if plan == 0:
                log(f"{name}: done already ({folder})")
                ran = False
            elif plan == 1:
                log(f"{name}: resuming {folder}")
                pipeline.Experiment.resume(folder, progress=progress, log=log).execute()
            else:
                check_new_folder(folder)
                source_from = scratch_from = None
                if donor:
                    entry["source_from"] = donor
                    source_from = out / (index["conditions"][donor]["folder"] if primary else donor)
                    if scratch:
                        entry["scratch_from"] = donor
                        scratch_from, source_from = source_from, None
                shared = (f"; the source task{' and the scratch runs' if scratch_from else ''} of {donor}"
                          if donor else "")
                log(f"{name}: {CONDITIONS[name] or 'defaults'}{shared} -> {folder}")
                pipeline.Experiment.create(folder, cfg, backend, progress=progress, log=log,
                                           source_from=source_from, scratch_from=scratch_from).execute()
        finally:
            # every execution of a condition (an interrupted one too) adds its wall time, so a study continued
            # over several calls reports the whole time, not its last call's
            started = (folder / "config.json").exists()
            if ran and started:
                segments.append(round(time.time() - t0, 3))
            done = (folder / "results.json").exists()
            res = json.loads((folder / "results.json").read_text()) if done else {}
            if started:
                index["conditions"][name] = {"folder": name, "overrides": CONDITIONS[name], "finished": done,
                                             "wall_s": round(sum(segments), 3) if segments else
                                             res.get("timings", {}).get("total_s"),
                                             "segments_s": segments}
                for key in ("source_from", "scratch_from"):
                    if entry.get(key):
                        index["conditions"][name][key] = entry[key]
                if primary:  # the others' "finished" would be False: their folders hold no report
                    index_path.write_text(json.dumps(index, indent=2))
    return index


# ------------------------------------------------------------------ the report


def is_study(folder) -> bool:
    """A study folder (``study.json``, its conditions in folders of their own) rather than a run folder: a
    folder with its own ``results.json`` is a run, even where a ``study.json`` was kept beside it (the
    kept quick studies of ``docs/data/cpu-fall-averse/``, their one run's files kept flat)."""
    f = Path(folder)
    return (f / "study.json").exists() and not (f / "results.json").exists()


def finished_runs(folder) -> list[tuple[str, Path]]:
    """``[(label, run folder)]`` of a study folder's finished conditions (``study/condition``) or of a plain
    run folder (its name); empty where nothing has finished (an interrupted study, no ``results.json``)."""
    f = Path(folder)
    if is_study(f):
        conds = json.loads((f / "study.json").read_text())["conditions"]
        return [(f"{f.name}/{name}", f / m["folder"]) for name, m in conds.items()
                if (f / m["folder"] / "results.json").exists()]
    return [(f.name, f)] if (f / "results.json").exists() else []


def load_results(folders) -> dict:
    """``{label: results dict}`` from study folders (every finished condition inside, ``study/condition``)
    and plain run folders (the folder's name; ``parent/name`` where two folders share a name, so that no
    run hides another)."""
    out = {}
    for f in map(Path, folders):
        runs = finished_runs(f)
        if not runs and not is_study(f):
            raise FileNotFoundError(f"{f}: neither a run folder (results.json) nor a study folder (study.json)")
        for label, run in runs:
            if label in out:
                label = f"{f.parent.name}/{label}"
            if label in out:
                raise ValueError(f"two runs would be reported as {label!r}, one of them {run}")
            out[label] = _with_looks(run)
    return out


REPORT_FILES = ("results.json", "second_look*.json", "config.json")


def keep_report_data(folders, dest) -> list[Path]:
    """Copy what :func:`load_results` reads from study or run ``folders`` (study.json, each run's
    results.json, config.json and post-hoc second looks; no checkpoints, no videos) into ``dest/<name>/``,
    so the report can be made again from ``dest`` once the run folders are gone. Conditions finished since
    the last copy are added: a file already in ``dest`` with the same bytes is left as it is, and ``study.json``
    is replaced only by one that holds every condition of the kept one unchanged or, where the kept one has
    it unfinished, carried on (its other fields the same, its kept ``segments_s`` still first). Any other
    existing file is never overwritten (a ``FileExistsError`` names it, and nothing is copied). Returns the
    copied folders."""
    import filecmp
    import shutil

    def continues(now: dict | None, kept: dict) -> bool:  # the same entry, or an unfinished one carried on
        if now == kept:
            return True
        if now is None or kept.get("finished", True):
            return False
        same = {k: v for k, v in kept.items() if k not in ("finished", "wall_s", "segments_s")}
        done = kept.get("segments_s", [])
        return (all(now.get(k) == v for k, v in same.items())
                and now.get("segments_s", [])[:len(done)] == done)

    def grows(new: Path, old: Path) -> bool:  # a study index that only gained conditions or carried them on
        a, b = (json.loads(x.read_text())["conditions"] for x in (new, old))
        return all(continues(a.get(name), meta) for name, meta in b.items())

    out = []
    for f in map(Path, folders):
        target = Path(dest) / f.name
        pairs = [(f / "study.json", target / "study.json")] if is_study(f) else []
        for _, run in finished_runs(f):  # what load_results reads: unfinished conditions are left out
            sub = target / run.relative_to(f) if run != f else target
            pairs += [(p, sub / p.name) for pattern in REPORT_FILES for p in sorted(run.glob(pattern))]
        pairs = [(a, b) for a, b in pairs if not (b.exists() and filecmp.cmp(a, b, shallow=False))]
        taken = [str(b) for a, b in pairs if b.exists() and not (b.name == "study.json" and grows(a, b))]
        if taken:
            raise FileExistsError(f"keep_report_data: {', '.join(taken[:3])} already exist(s) with other "
                                  "contents: refusing to overwrite")
        for a, b in pairs:
            b.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(a, b)
        out.append(target)
    return out


def _with_looks(folder: Path) -> dict:
    """A run's results, with the post-hoc second looks kept beside it (``second_look*.json``, written by
    ``benchmarks/fidelity.py --json``) under ``"_posthoc_looks"``."""
    res = json.loads((folder / "results.json").read_text())
    looks = {p.name: json.loads(p.read_text()) for p in sorted(folder.glob("second_look*.json"))}
    looks = {k: v for k, v in looks.items() if isinstance(v, dict) and "fidelity" in v}
    if looks:
        res["_posthoc_looks"] = looks
    return res


def three_posture_share(res: dict, generation: int = -1) -> float:
    """Share of 3-posture individuals in the source populations at ``generation`` (Fig. 11)."""
    c = np.asarray(res["source"]["posture_counts"], float)[:, generation]  # [seeds, K]
    return float(c[:, 0].sum() / c.sum())


def _fmt_metric(m: dict) -> str:
    lo, hi = m["ci95"]
    holm = f"Holm {m['p_holm']:.3g}, " if "p_holm" in m else ""
    return (f"{m['mean']:+.3f} [{lo:+.3f}, {hi:+.3f}], r = {m['effect_size']:+.2f}, "
            f"p = {m['p_value']:.3g} ({holm}floor {m['min_p']:.3g})")


LEVELLED = 0.01  # Fig. 10's curve has levelled off when its last tenth of generations adds less than this share


def fig10_shape(curve) -> tuple[bool, int, float]:
    """Whether a best-fitness curve over generations (Fig. 10) rises (its end more than 1% above its start),
    the generations of its last tenth (at least 1), and the share of the whole rise they add (0 where it
    does not rise); below :data:`LEVELLED` the curve has levelled off."""
    curve = np.asarray(curve, float)
    tail = max(1, (len(curve) - 1) // 10)
    rise = curve[-1] - curve[0]
    rises = bool(curve[-1] > curve[0] + 0.01 * abs(curve[0]))
    return rises, tail, float((curve[-1] - curve[-1 - tail]) / rise) if rises else 0.0


def claim_rows(res: dict) -> list:
    """The paper's claims, each with our number and whether it holds here."""
    m, v = res["metrics"], res["verdict"]
    src = np.asarray(res["source"]["best"])
    seeds = src.shape[0]
    g = len(res["evaluations"]) - 1
    share = three_posture_share(res)
    lengths = res["best_gaits"]["source"]["length"]
    curve = src.mean(axis=0)
    rises, tail, tail_share = fig10_shape(curve)
    rows = [
        ("Fig. 10: the best fitness on flat ground rises and levels off",
         f"best (mean of {seeds} seeds) {src[:, 0].mean():.2f} -> {src[:, g // 2].mean():.2f} (half way) -> "
         f"{src[:, -1].mean():.2f} (generation {g})"
         + (f"; {100 * tail_share:.1f}% of the rise in the last {tail} generations" if rises else ""),
         ("yes" if tail_share < LEVELLED else "partly: still rising") if rises else "no"),
        ("Fig. 11: 3-posture individuals reach about 80% and stay", f"{100 * share:.0f}% at generation {g}",
         "yes" if share >= 0.7 else ("partly" if share > 0.4 else "no")),
        ("Fig. 11: the best individual has 3 postures",
         f"{sum(n == 3 for n in lengths)} of {len(lengths)} seeds' best source gaits", 
         "yes" if all(n == 3 for n in lengths) else ("partly" if any(n == 3 for n in lengths) else "no")),
    ]
    for key, text in (("jumpstart", "Fig. 14: jumpstart (initial best, transfer - scratch)"),
                      ("time_to_threshold", "Fig. 14: time to threshold (evaluations saved)"),
                      ("asymptotic", "Fig. 14: asymptotic performance (last 10% of generations)"),
                      ("area_ratio", "transfer ratio (area under the curves)")):
        says = v[key]["says"]
        holds = "yes" if v[key]["significant"] and v[key]["favours_transfer"] else (
            "direction only" if v[key]["favours_transfer"] else "no")
        rows.append((text, _fmt_metric(m[key]) + f"; {says}", holds))
    tc = m.get("total_cost")
    if tc:
        rows.append(("'calculation cost can be reduced' counting the source task's cost",
                     f"time to threshold {_fmt_metric(tc['time_to_threshold'])}; area ratio {tc['area_ratio']['mean']:+.3f}",
                     "yes" if tc["time_to_threshold"]["mean"] > 0 and tc["time_to_threshold"]["p_value"] < 0.05 else "no"))
    val = validation_of(res)
    if val:
        d = val["difference"]
        rows.append(("(ours) final gaits validated: each run's best chosen among its "
                     f"{val['candidates']} best on {val['rollouts_per_gait']} fresh rollouts, scored on as many others",
                     f"transfer - scratch {_fmt_metric(d)}; the GA's best lost "
                     f"{100 * val['target_transfer']['median_ga_best_drop']:.1f}% / "
                     f"{100 * val['target_scratch']['median_ga_best_drop']:.1f}% (transfer / scratch, median) of its "
                     "GA fitness on fresh starts", "-"))
    gen = res.get("generalisation") or {}
    if gen:
        rows.append(("(ours) generalisation to unseen rough terrains",
                     f"transfer {gen['transfer_mean']:.2f} vs scratch {gen['scratch_mean']:.2f}, "
                     f"p = {gen['test']['p_value']:.3g}", "-"))
    return rows


def validation_of(res: dict) -> dict | None:
    """The validation of a run's final target gaits: its own (``results.json``), else a post-hoc look's
    (``benchmarks/fidelity.py --validate``), else None."""
    if res.get("validation"):
        return res["validation"]
    looks = [v["validation"] for _, v in sorted(res.get("_posthoc_looks", {}).items()) if v.get("validation")]
    return looks[-1] if looks else None


def fidelity_line(res: dict) -> str:
    fid = res.get("fidelity")
    if not fid:
        return "fidelity not checked"
    o = fid["overall"]
    return (f"best gaits re-evaluated (other backend, converged solver): median drop {100 * o['median_drop']:+.1f}%, "
            f"worst {100 * o['worst_drop']:+.1f}%, {o['failed_gaits']} gaits with a failed rollout")


LOOK_TEXT = {"final": "final best target gaits (each seed's best with transfer against its best without: the "
                      "asymptotic comparison)",
             "initial": "initial populations' best target gaits (the jumpstart), the populations rebuilt and "
                        "evaluated again as at generation 0"}


def second_look_tables(res: dict, rows: dict, validated: bool | None = None) -> list:
    """Markdown tables of :func:`second_look_rows` (``rows = {"final" | "initial": rows}``) of ``res``.

    ``validated``: whether the final gaits looked at are validated ones (default: ``res`` has a validation);
    a post-hoc look without ``--validate`` at a run that validated looks at the run's validated gaits."""
    validated = bool(res.get("validation")) if validated is None else validated
    lines = []
    for which, what in LOOK_TEXT.items():
        second = rows.get(which)
        if not second:
            continue
        # every check of a group records the same reported fitness: the GA's, or the validation score of
        # validated final gaits
        gt, gs = (np.asarray(next(iter(res["fidelity"][g].values()))["ga"], float) for g in SECOND_LOOK_GROUPS[which])
        kind = "validated (scored)" if which == "final" and validated else "GA"
        what = what.replace("each seed's best", "each seed's validated best") if kind != "GA" else what
        lines += [f"Second look at the {what}; {kind} fitness {gt.mean():.3f} against {gs.mean():.3f}, difference "
                  f"{(gt - gs).mean():+.3f}; re-simulated:", "",
                  "| re-simulated with | transfer | scratch | difference [95% CI], r, p (floor) |",
                  "|---|---:|---:|---|"]
        for look, t, sc, d in second:
            lines.append(f"| {look} | {t:.3f} | {sc:.3f} | {d['mean']:+.3f} [{d['ci95'][0]:+.3f}, "
                         f"{d['ci95'][1]:+.3f}], r = {d['effect_size']:+.2f}, p = {d['p_value']:.3g} "
                         f"({d['min_p']:.3g}) |")
        lines.append("")
    return lines


CLAIMS_HEADER = "| the paper says | we measure | holds here? |"


def results_markdown(results: dict, figures_dir: Path | None = None, title: str = "Results") -> str:
    """``docs/results.md`` from ``{label: results dict}`` (see :func:`load_results`)."""
    lines = [f"# {title}", "",
             "Made by `python experiments/report.py FOLDER ...` from the run and study folders named below; "
             "every number is read from their `results.json`. Intervals: bootstrap 95% of the mean over seeds; "
             "r: matched-pairs rank-biserial effect size; p: exact two-sided Wilcoxon signed-rank, Holm-corrected "
             "over the four transfer measures; floor: the smallest p the number of seeds allows.", ""]
    second_looks = {label: {w: second_look_rows(res, w) for w in ("final", "initial")}
                    for label, res in results.items()}
    for label, res in results.items():
        cfg = res.get("config", {})
        e = cfg.get("experiment", {})
        seeds = len(res["source"]["best"])
        warp = res["backend"] == "mjx" and cfg.get("control", {}).get("mjx_impl") == "warp"
        lines += [f"## {label}", "",
                  f"{seeds} seeds x {e.get('source_trials', '?')} source trials, K = {cfg.get('mgg', {}).get('families', '?')} "
                  f"families, {len(res['evaluations']) - 1} + {len(res['target']['evaluations']) - 1} generations, "
                  f"{res['evaluations'][-1]} evaluations per source run, backend {res['backend']}"
                  f"{' (MuJoCo Warp)' if warp else ''}; "
                  f"{fidelity_line(res)}.", "",
                  CLAIMS_HEADER, "|---|---|---|"]
        for claim, ours, holds in claim_rows(res):
            lines.append(f"| {claim} | {ours} | {holds} |")
        lines.append("")
        lines += second_look_tables(res, second_looks[label])
        for name, look in res.get("_posthoc_looks", {}).items():
            ic = look.get("initial_check") or {}
            lines += [f"Post-hoc second look `{name}` (`{look.get('command', 'benchmarks/fidelity.py')}`, "
                      f"backend {look.get('backend', '?')}; \"run's physics\" below means that backend"
                      + (f"; the initial populations rebuilt there give bests within "
                         f"{ic['max_abs_difference']:.2g} of the recorded generation 0" if "max_abs_difference" in ic
                         else "") + "):", ""]
            lines += second_look_tables(look, {w: second_look_rows(look, w) for w in ("final", "initial")},
                                        validated=bool(look.get("validation") or res.get("validation")))
    studies: dict = {}  # {study folder: {condition: label}}, one ablation table each
    for k in results:
        if "/" in k:
            folder, name = k.split("/", 1)
            studies.setdefault(folder, {})[name] = k
    for folder, conds in studies.items():
        if len(conds) < 2:
            continue
        lines += [f"## Ablations ({folder})" if len(studies) > 1 else "## Ablations", "",
                  "| condition | 3-posture share (Fig. 11) | jumpstart | time to threshold | asymptotic | area ratio "
                  "| final best re-simulated: new starts / other backend / converged "
                  "| initial best re-simulated: new starts / other backend / converged | final best validated |",
                  "|---|---:|---|---|---|---|---|---|---|"]
        for name, label in conds.items():
            res = results[label]
            m = res["metrics"]
            # evaluations saved run into the thousands: whole numbers there, not 1.11e+03
            cell = lambda k: (f"{m[k]['mean']:+.0f}" if abs(m[k]["mean"]) >= 100 else f"{m[k]['mean']:+.3g}") + \
                f" (p {m[k]['p_holm']:.2g})"
            looks = []
            posthoc = res.get("_posthoc_looks", {})
            best_look, validated = table_looks(res, second_looks[label])
            mark = " *" if res.get("fidelity") and not posthoc and "initial_check" not in res else ""
            for which in ("final", "initial"):
                again = {check: d for check, _, _, d in best_look[which]}
                looks.append(" / ".join(f"{again[SECOND_LOOK[c]]['mean']:+.2f} (p {again[SECOND_LOOK[c]]['p_value']:.2g})"
                                        if SECOND_LOOK[c] in again else "-"
                                        for c in ("same_starts", "other_backend", "converged")))
            lines.append(f"| {name}{mark} | {100 * three_posture_share(res):.0f}% | {cell('jumpstart')} | "
                         f"{cell('time_to_threshold')} | {cell('asymptotic')} | {cell('area_ratio')} | "
                         f"{looks[0]} | {looks[1]} | {validated_cell(validated)} |")
        lines += ["", "Holm-corrected p in the transfer measures' columns; \"final best re-simulated\" is the asymptotic "
                  "comparison again on the final best gaits simulated anew, \"initial best re-simulated\" the "
                  "jumpstart again on the initial populations' best gaits (transfer - scratch, uncorrected p), as "
                  "in each condition's "
                  "second-look tables; - where the run predates the initial-best look. Which look fills a column: "
                  "for the final gaits and their validation, a post-hoc look at validated gaits "
                  "(`second_look*.json` with a `validation`) where there is one, else another post-hoc look and the "
                  "run's own validation, else the run's own look and validation; for the initial gaits, a "
                  "post-hoc look of them, else the run's own; * marks a condition whose only "
                  "look is the run's own from before 2026-12-15, when the transfer and scratch gaits were "
                  "re-simulated from different starts (start noise in the difference: see `share0`). \"Final best "
                  "validated\": each seed's best final gait with transfer against without, chosen and scored on fresh "
                  "starts (the validation; uncorrected p), - where it was not made.", ""]
        if REFERENCE in conds:
            lines += against_reference_table({n: results[lab] for n, lab in conds.items()}, REFERENCE)
        for ref, names in nested_references(conds).items():
            lines += against_reference_table({n: results[conds[n]] for n in (ref, *names)}, ref)
    if figures_dir is not None:
        lines += figures(results, Path(figures_dir))
    return "\n".join(lines) + "\n"


REFERENCE = "default"

# what a condition is compared on against the reference, seed by seed: (column, where the per-seed values are)
REFERENCE_COLUMNS = (("flat best, GA records", lambda r: np.asarray(r["source"]["best"], float)[:, -1]),
                     ("flat best re-simulated, 4 x E new starts", lambda r: _source_look(r, "fresh_starts")),
                     ("flat best re-simulated, converged", lambda r: _source_look(r, "converged")),
                     ("final best validated, transfer", lambda r: _validated(r, "target_transfer")),
                     ("final best validated, scratch", lambda r: _validated(r, "target_scratch")))


def _source_look(res: dict, check: str):
    """The best flat gaits re-simulated by ``check``: the newest post-hoc look with them, else the run's own."""
    looks = [v["fidelity"] for _, v in sorted(res.get("_posthoc_looks", {}).items())
             if check in (v["fidelity"].get("source") or {})]
    fid = looks[-1] if looks else (res.get("fidelity") or {})
    rec = (fid.get("source") or {}).get(check)
    return np.asarray(rec["re"], float) if rec else None


def _validated(res: dict, group: str):
    """The validated final gaits' scores of ``group``, from the validation the ablation table shows."""
    _, val = final_look(res)
    return np.asarray(val[group]["fitness"], float) if val else None


def nested_references(names) -> dict:
    """``{condition: [conditions that extend it]}`` over the known conditions among ``names``: a condition
    extends another (not :data:`REFERENCE`, which every condition extends) when it sets every field of it to
    the same value and more (``samples2`` extends ``iter4_torque1.0``); each is listed under the nearest
    condition it extends, the one that sets the most fields, so that the report can compare it with that one
    too, seed by seed, where the study's reference differs from it in more than the named fields."""
    known = [n for n in names if n in CONDITIONS]
    nested: dict = {}
    for name in known:
        own = set(CONDITIONS[name].items())
        bases = [r for r in known if r not in (name, REFERENCE) and set(CONDITIONS[r].items()) < own]
        if bases:
            nested.setdefault(max(bases, key=lambda r: len(CONDITIONS[r])), []).append(name)
    return nested


def against_reference_table(conds: dict, reference: str = REFERENCE) -> list:
    """Markdown lines: each condition of one study against ``reference``, paired by seed, on the search
    itself (the best flat gaits, in the GA's records and simulated again) and on the validated final target
    gaits (:data:`REFERENCE_COLUMNS`). A cell gives the two means, the mean difference and the exact
    Wilcoxon p (uncorrected); "same runs" where the condition's values equal the reference's seed for seed
    (a condition that took over the reference's source task or scratch runs, looked at deterministically);
    "-" where either lacks the look or the seed counts differ. Seed i of every condition is paired with seed
    i of the reference: the study runs every condition with the same seeds. A second table gives the
    validated final gaits simulated again (:func:`_final_look`) the same way, condition - reference."""
    ref = conds[reference]
    lines = [f"Each condition against `{reference}`, paired by seed (condition vs {reference}, difference, exact "
             "two-sided Wilcoxon p, uncorrected): the search itself (the best flat gaits of the last source "
             "generation, as recorded and simulated again) and the validated final target gaits, with and without "
             "transfer. \"same runs\": equal seed for seed (the condition took over those runs).", "",
             "| condition | " + " | ".join(c for c, _ in REFERENCE_COLUMNS) + " |",
             "|---|" + "---|" * len(REFERENCE_COLUMNS)]
    for name, res in conds.items():
        if name == reference:
            continue
        cells = [_paired_cell(get(res), get(ref)) for _, get in REFERENCE_COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    checks = [c for c in SECOND_LOOK if any(_final_look(r, g, c) is not None for r in conds.values()
                                             for g in SECOND_LOOK_GROUPS["final"])]
    if not checks:
        return lines + [""]
    lines += ["", f"The final best gaits of the last columns simulated again (the look that fills the ablation "
              f"table's final columns), condition - {reference} seed by seed, exact Wilcoxon p (uncorrected). "
              "Native MuJoCo gives the same gaits the same numbers in every look; MJX, where it is the other "
              "backend, only in looks that batch them alike (looks made before 2026-12-17 batched each group "
              "apart: `docs/design.md`, \"The other backend's look is one draw\"), so \"same runs\" can be "
              "missing there.", "",
              "| condition, runs | " + " | ".join(SECOND_LOOK[c] for c in checks) + " |",
              "|---|" + "---|" * len(checks)]
    for name, res in conds.items():
        for group in SECOND_LOOK_GROUPS["final"] if name != reference else ():
            cells = [_paired_cell(_final_look(res, group, c), _final_look(ref, group, c), means=False)
                     for c in checks]
            lines.append(f"| {name}, {group.split('_')[1]} | " + " | ".join(cells) + " |")
    return lines + [""]


def _paired_cell(a, b, means: bool = True) -> str:
    """One cell of :func:`against_reference_table`: ``a`` against ``b`` seed by seed."""
    if a is None or b is None or len(a) != len(b) or not len(a):
        return "-"
    if np.array_equal(a, b):
        return "same runs"
    head = f"{a.mean():.2f} vs {b.mean():.2f}, " if means else ""
    return f"{head}{(a - b).mean():+.2f} (p {metrics.paired_test(a, b)['p_value']:.2g})"


def _final_look(res: dict, group: str, check: str):
    """The final best gaits of ``group`` re-simulated by ``check``, from the look the report shows for them
    (:func:`final_look`)."""
    rec = ((final_look(res)[0].get("fidelity") or {}).get(group) or {}).get(check)
    return np.asarray(rec["re"], float) if rec else None


def table_looks(res: dict, own: dict) -> tuple[dict, dict | None]:
    """The second looks one row of the ablation table shows, ``({"final" | "initial": rows}, validation)``.

    Final gaits: the newest post-hoc look that validated (``fidelity.py --validate``) with its validation, else
    the newest other post-hoc look, else the run's own (``own``), both with the run's own validation if any
    (a run that validated reports its validated gaits, and a look at its best gaits looks at those). Initial
    gaits: a post-hoc look with them, else the run's own. A post-hoc native look re-validates
    deterministically: its scratch gaits get the same numbers in every condition that took over the same
    scratch runs, where MJX on a GPU need not."""
    look, validation = final_look(res)
    final = own["final"] if look is res else second_look_rows(look, "final")
    posthoc = res.get("_posthoc_looks", {})
    with_initial = [n for n in sorted(posthoc) if not posthoc[n].get("validation")
                    and second_look_rows(posthoc[n], "initial")]
    initial = second_look_rows(posthoc[with_initial[-1]], "initial") if with_initial else own["initial"]
    return {"final": final, "initial": initial}, validation


def final_look(res: dict) -> tuple[dict, dict | None]:
    """The look at a run's final gaits that its report shows, ``(look, validation)``: the newest post-hoc look
    that validated (``fidelity.py --validate``) with its validation, else the newest other post-hoc look, else
    ``res`` itself, both with the run's own validation if any. ``look["fidelity"]`` holds the checks."""
    posthoc = res.get("_posthoc_looks", {})
    checked = [n for n in sorted(posthoc) if posthoc[n].get("validation")]
    if checked:
        return posthoc[checked[-1]], posthoc[checked[-1]]["validation"]
    plain = sorted(posthoc)
    return (posthoc[plain[-1]] if plain else res), res.get("validation")


def validated_cell(val: dict | None) -> str:
    """An ablation table's cell of a validation record (:func:`table_looks`)."""
    if not val:
        return "-"
    d = val["difference"]
    return f"{d['mean']:+.2f} (p {d['p_value']:.2g})"


def _figure_label(line: str, labels) -> str | None:
    """The result label among ``labels`` whose figure (``img/results_<label, / as _>_figN.png``) ``line`` shows."""
    import re

    found = re.search(r"\(img/results_(.+)_fig\d+\.png\)", line)
    slugs = {label.replace("/", "_"): label for label in labels}
    return slugs.get(found.group(1)) if found else None


def _sections(text: str) -> tuple[str, list]:
    """``(head, [(heading, part), ...])``: a markdown text split at its ``## `` headings (each part keeps its own)."""
    import re

    parts = re.split(r"(?m)^(?=## )", text)
    return parts[0], [(part.split("\n", 1)[0][3:].strip(), part.rstrip("\n") + "\n\n") for part in parts[1:]]


def update_report(old: str, new: str, keep_head: bool = True) -> str:
    """Splice a report made from some folders (``new``, :func:`results_markdown`) into an existing one (``old``).

    A result section of ``new`` replaces the section of ``old`` with the same heading, where the text
    stands; one that ``old`` lacks follows the last section of its study folder there (a new study leads).
    The ablation table of a study (``## Ablations`` or ``## Ablations (folder)``) is kept as
    ``Ablations (folder)`` and replaces the one of that folder, or stands before the other ablation
    tables. Figures: each result's image lines replace its old ones, new ones stand with their study.
    Every other section of ``old`` (other studies, baselines, sections written by hand) is kept as it
    is, in its place; ``keep_head`` keeps ``old``'s text above the first section, else ``new``'s.
    """
    head_old, old_parts = _sections(old)
    head_new, new_parts = _sections(new)
    is_result = lambda part: CLAIMS_HEADER in part  # a run's or a condition's section (claims table)
    results = [(h, part) for h, part in new_parts if is_result(part)]
    folders = list(dict.fromkeys(h.split("/", 1)[0] for h, _ in results))
    ablations = {}
    for h, part in new_parts:
        if h == "Ablations" and len(folders) == 1:
            h, part = f"Ablations ({folders[0]})", part.replace("## Ablations", f"## Ablations ({folders[0]})", 1)
        if h.startswith("Ablations ("):
            ablations[h] = part
    new_figs = {}  # result label -> its image lines
    for h, part in new_parts:
        if h == "Figures":
            for line in part.splitlines():
                label = _figure_label(line, [x for x, _ in results])
                if label is not None:
                    new_figs.setdefault(label, []).append(line)
    out = [(h, part) for h, part in old_parts]
    headings = [h for h, _ in out]
    for label, part in results:
        if label in headings:
            out[headings.index(label)] = (label, part)
            continue
        folder = label.split("/", 1)[0]
        same = [i for i, h in enumerate(headings) if "/" in label and h.split("/", 1)[0] == folder
                and is_result(out[i][1])]
        firsts = [i for i, (h, part) in enumerate(out) if is_result(part)]
        at = same[-1] + 1 if same else (firsts[0] if firsts else len(out))
        out.insert(at, (label, part))
        headings.insert(at, label)
    for h, part in ablations.items():
        if h in headings:
            out[headings.index(h)] = (h, part)
        else:
            others = [i for i, x in enumerate(headings) if x.startswith("Ablations")]
            at = others[0] if others else (headings.index("Figures") if "Figures" in headings else len(out))
            out.insert(at, (h, part))
            headings.insert(at, h)
    if new_figs:
        old_figs: dict = {}  # label (None: an image of no result section) -> its lines, as they stand
        if "Figures" in headings:
            for line in out[headings.index("Figures")][1].splitlines()[1:]:
                if line.strip():
                    old_figs.setdefault(_figure_label(line, headings), []).append(line)
        groups = {**{k: v for k, v in old_figs.items() if k is not None}, **new_figs}
        body = ["## Figures", ""]
        for label in (h for h in headings if h in groups):
            body += groups[label] + [""]
        body += old_figs.get(None, [])
        part = "\n".join(body).rstrip("\n") + "\n\n"
        if "Figures" in headings:
            out[headings.index("Figures")] = ("Figures", part)
        else:
            out.append(("Figures", part))
            headings.append("Figures")
    head = head_old if keep_head else head_new
    return (head.rstrip("\n") + "\n\n" + "".join(part for _, part in out)).rstrip("\n") + "\n"


def figures(results: dict, folder: Path) -> list:
    """Fig. 11 and Fig. 14 of every result into ``folder``; markdown lines that show them."""
    from mjx_hexapod import viz
    from mjx_hexapod.writers import save_figures

    folder.mkdir(parents=True, exist_ok=True)
    lines = ["## Figures", ""]
    for label, res in results.items():
        slug = label.replace("/", "_")
        t = res["target"]
        figs = {f"results_{slug}_fig11.png": viz.posture_count_figure(
                    np.asarray(res["source"]["posture_counts"]), res["config"]["mgg"]["min_postures"],
                    title=f"Fig. 11, {label}"),
                f"results_{slug}_fig14.png": viz.transfer_figure(
                    t["transfer"]["best"], t["transfer"]["mean"], t["scratch"]["best"], t["scratch"]["mean"],
                    evaluations=t["evaluations"], title=f"Fig. 14, {label}")}
        save_figures(figs, folder)
        lines += [f"![{name}](img/{name})" for name in figs] + [""]
    return lines


def baselines_section(folder, figures_dir: Path | None = None) -> str:
    """The baselines' table and figure (a folder of ``experiments/baselines.py``) as a report section."""
    import shutil

    from mjx_hexapod import baselines

    folder = Path(folder)
    done = (folder / "baselines.json").exists()
    if not done and not (folder / "baselines.partial.json").exists():
        raise FileNotFoundError(f"{folder}: neither baselines.json nor baselines.partial.json")
    res = json.loads((folder / ("baselines.json" if done else "baselines.partial.json")).read_text())
    cfg = res.get("config", {})
    e = cfg.get("experiment", {})
    lines = [f"## Baselines at equal evaluations ({folder.name})", "",
             f"`{folder.name}`: MGG (variable-length chromosomes, no transfer) against evosax strategies over a "
             f"fixed {res['postures']}-posture genome, {res['runs']} runs ({e.get('seeds', '?')} seeds x "
             f"{e.get('source_trials', '?')} trials), {res['budget']} evaluations a run, the same task, fitness "
             "and run seeds for every method; best fitness seen so far, and the solution behind it re-evaluated."
             + ("" if done else " **Partial**: the run was stopped before every method had finished "
                "(`baselines.partial.json`); the rows are the methods that had.")
             + (f" Joined from {len(res['merged_from'])} calls of the same comparison (`experiments/baselines.py "
                "--merge`), each with its own tasks." if res.get("merged_from") else ""),
             "", baselines.table(res), ""]
    if figures_dir is not None:
        Path(figures_dir).mkdir(parents=True, exist_ok=True)
        name = f"baselines_{folder.name}.png"
        if (folder / "baselines.png").exists():
            shutil.copy(folder / "baselines.png", Path(figures_dir) / name)
        else:  # a folder kept without its figure (docs/data): drawn again from the curves
            baselines.figure(res).savefig(Path(figures_dir) / name, dpi=110)
        lines += [f"![{name}](img/{name})", ""]
    return "\n".join(lines)
