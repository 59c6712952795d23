"""After the last generation: the best gaits simulated again (fidelity), on unseen terrains, and for videos.

A gait's GA fitness is one (possibly lucky) evaluation among many; before a
number is reported it gets a second look (:func:`fidelity_checks`):

* ``other_backend``: the same evaluation (same sample count, fresh starts)
  on the other simulator (MJX float32 against native float64);
* ``converged``: native MuJoCo with a converged solver
  (``FIDELITY_ITERATIONS`` Newton and line-search iterations) at half the
  timestep;
* ``same_starts``: the run's own physics from the starts of those two, so
  that their drop against it is what the simulator changes. The three
  looks take ``experiment.fidelity_copies`` starts a gait (each of
  ``fitness.samples`` rollouts), the same for all three;
* ``fresh_starts``: ``experiment.fidelity_starts`` new perturbed starts per
  gait on the run's own backend;
* ``unseen_terrains`` (target gaits): the ``experiment.generalisation_terrains``
  rough terrains the search never saw, ``fidelity_starts`` starts each.

The jumpstart gets the same look (:func:`initial_best`): each target run's
initial population is rebuilt from the source's best gaits and the run's
keys, evaluated again exactly as at generation 0 (which must reproduce the
recorded initial best), and its best gait re-simulated by every check but
the unseen terrains.

Every check reports, per gait, the GA fitness, the re-evaluated fitness,
the relative drop ``(ga - re) / |ga|`` and the failed rollouts by cause,
and a summary (median and worst drop, failures). Re-evaluations on the
run's backend reuse one compiled program per terrain kind (starts are
perturbed by a traced switch, gaits packed into the population's shape), so
the report adds no MJX compilation.

:func:`evaluate_run` also makes the rollouts the videos show: each is
simulated once, natively, with its states recorded, scored by the same
fitness, and rendered from exactly those states.

Inside a run (:meth:`mjx_hexapod.pipeline.Experiment.execute`) each finished
part of this evaluation (the validation, the initial populations' look, the
fidelity checks, the unseen terrains) is kept in the run folder's
``evaluation/`` until ``results.json`` is written, so that a run stopped
during its evaluation redoes only the parts it had not finished when it is
resumed (:func:`kept_part`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import pickle
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod.config import Config, override
from mjx_hexapod.fitness import CAUSES, Fitness
from mjx_hexapod.genome import Chromosome, concatenate
from mjx_hexapod.programs import StoredProgram, code_hash, keep_file
from mjx_hexapod.task import HexapodTask

FIDELITY_ITERATIONS = 50
CHECKS = ("other_backend", "converged", "fresh_starts", "unseen_terrains")


@contextlib.contextmanager
def timed(experiment, name: str):
    """Adds the wall seconds of the block to ``experiment.timings[name]`` (where the experiment keeps timings):
    the report's stages, each summed over its groups, so a run's ``results.json`` says where they went."""
    t0 = time.time()
    try:
        yield
    finally:
        timings = getattr(experiment, "timings", None)
        if timings is not None:
            timings[name] = round(timings.get(name, 0.0) + time.time() - t0, 3)


def run_fingerprint(experiment) -> str:
    """What an evaluation part depends on: the package's code and versions, the config, the backend, and every
    generation's record of the search (a run resumed from its checkpoints to the same end has the same record)."""
    h = hashlib.sha256(code_hash().encode())
    h.update(json.dumps(experiment.config.to_dict(), sort_keys=True, default=str).encode())
    h.update(str(experiment.backend).encode())
    for name in sorted(experiment.history):
        for field in sorted(experiment.history[name] or ()):  # None: a task this run does not have
            h.update(f"{name}.{field}".encode())
            h.update(np.ascontiguousarray(experiment.history[name][field]).tobytes())
    features = getattr(experiment, "features", None)
    if features is not None:
        h.update(np.ascontiguousarray(np.asarray(features)).tobytes())
    return h.hexdigest()


def kept_part(keep, name: str, fingerprint: str, compute, experiment=None):
    """Part ``name`` of a run's evaluation: read back from ``keep/name.pkl`` where an interrupted evaluation of
    the same run (``fingerprint``, :func:`run_fingerprint`) left it, else ``compute()``, kept there for a resume
    (written whole or not at all; a folder that cannot be written keeps nothing). ``keep`` None: computed,
    nothing kept. A part read back is named in
    ``experiment.timings["evaluation_kept"]``; its own timings are those of the call that computed it."""
    if keep is None:
        return compute()
    timings = getattr(experiment, "timings", None)
    if timings is None:
        timings = {}
    path = Path(keep) / f"{name}.pkl"
    if path.exists():
        try:
            with path.open("rb") as f:
                saved = pickle.load(f)
        except Exception:  # a part from another version of the package, or unreadable: computed again
            saved = None
        if isinstance(saved, dict) and saved.get("fingerprint") == fingerprint:
            timings.setdefault("evaluation_kept", []).append(name)
            timings.update(saved.get("timings", {}))
            return saved["value"]
    before = dict(timings)
    value = jax.device_get(compute())
    keep_file(path, pickle.dumps({"fingerprint": fingerprint, "value": value,
                              "timings": {k: v for k, v in timings.items() if before.get(k) != v}}))
    return value


def converged_config(config: Config) -> Config:
    """The reference physics: half the timestep, a converged Newton solve."""
    return override(config, {"control.timestep": config.control.timestep / 2,
                             "control.solver_iterations": FIDELITY_ITERATIONS,
                             "control.ls_iterations": FIDELITY_ITERATIONS})


def relative_drop(ga, re) -> np.ndarray:
    """``(ga - re) / |ga|``: how much of its GA fitness a gait loses when simulated again."""
    ga, re = np.asarray(ga, float), np.asarray(re, float)
    return (ga - re) / np.maximum(np.abs(ga), 1e-9)


def drop_stats(drop, prefix: str = "") -> dict:
    """``{prefix}median_drop`` and ``{prefix}worst_drop`` of relative drops: the fidelity bars' two figures."""
    drop = np.asarray(drop, float)
    return {f"{prefix}median_drop": float(np.median(drop)), f"{prefix}worst_drop": float(np.max(drop))}


def _summary(ga, re, failures, rollouts, distance=None, config: Config | None = None) -> dict:
    drop = relative_drop(ga, re)
    extra = {}
    if distance is not None:  # mean speed of each gait [m/s] (the distance term is eta_d f_d over the episode)
        speed = np.asarray(distance, float) / config.fitness.eta_d / (config.walk_steps * config.control.timestep)
        extra["speed"] = [float(x) for x in speed]
    return {**extra, "ga": [float(x) for x in ga], "re": [float(x) for x in re], "drop": [float(x) for x in drop],
            **drop_stats(drop),
            "failed_rollouts": int(np.sum(failures)), "rollouts": int(rollouts),
            "failed_gaits": int(np.sum(np.asarray(failures) > 0))}


def _causes(fit: Fitness) -> dict:
    return {c: int(np.sum(np.asarray(getattr(fit, c)))) for c in CAUSES}


def _packed_rows(task: HexapodTask, tables, pop: Chromosome, keys, perturb) -> Fitness:
    """Program rows: row ``r`` evaluates ``pop[r]`` with key ``keys[r]`` on ``task`` with the block table
    ``tables[r]`` (None where the task moves no blocks), so one call can hold several terrains' rows."""
    return jax.vmap(lambda tb, x, k: task.with_table(tb).evaluate(x, k, perturb=perturb))(tables, pop, keys)


class PackedEvaluator:
    """Evaluates any number of (gait, start-key) slots with one compiled program of a fixed shape.

    The shape is ``[runs, population]`` (the task's own initial evaluation),
    each slot evaluated with ``fitness.samples`` rollouts; ``perturb`` is a
    traced switch, so perturbed and unperturbed calls share the program, and
    so do tasks on other terrain seeds: each row carries its own block table
    (:meth:`HexapodTask.with_table`), so the rows of one call may lie on
    different terrains (:meth:`on_terrains`).
    """

    def __init__(self, runs: int, population: int, config: Config):
        self.runs, self.population, self.config = runs, population, config
        self.evaluate_runs = StoredProgram(_packed_rows, "packed_evaluation",
                                           when=lambda task, *rest: task.backend == "mjx")

    def __call__(self, task: HexapodTask, gaits: Chromosome, copies: int, key, perturb: bool = True,
                 exact: bool | None = None) -> Fitness:
        """Fitness ``[G, copies]`` of every gait from ``copies`` starts (each of ``fitness.samples`` rollouts).

        Each program row holds one copy ``c`` of a block of up to ``population`` gaits, with key
        ``fold_in(key, c)``: one call's chromosomes share their starts (common random numbers), so copies
        must sit in different rows to see different starts, and gaits compared copy by copy see the same
        ones. Rows are filled with (copy, block) jobs, so no row simulates a copy twice.

        ``exact`` (default: on the native backend) simulates every (copy, gait) once in one call of shape
        ``[copies, G]`` instead: the same numbers (a gait's starts depend on the key only, not on its place
        or the batch's size), without the padding of the fixed shape, which only saves MJX a compilation.
        """
        return self.on_terrains([task], gaits, copies, [key], perturb, exact)[0]

    def rows(self, task: HexapodTask, pop: Chromosome, keys, perturb) -> Fitness:
        """The program itself on one task: ``pop[R, ...]`` with keys ``keys[R]``, every row on ``task``."""
        return self.evaluate_runs(task, _tables(task, pop.length.shape[0]), pop, keys, perturb)

    def on_terrains(self, tasks: list[HexapodTask], gaits: Chromosome, copies: int, keys: list,
                    perturb: bool = True, exact: bool | None = None) -> list[Fitness]:
        """``[self(task, gaits, copies, key) for task, key in zip(tasks, keys)]``, with the rows of all
        tasks packed together: tasks that differ only in their block table (terrain seeds of one size)
        share the program's calls, so T terrains' few rows fill calls that would each be mostly padding.
        Each row's computation is its own, so the numbers are those of one call per task (tested)."""
        if len(tasks) != len(keys):
            raise ValueError(f"on_terrains: {len(tasks)} tasks but {len(keys)} keys")
        g = gaits.length.shape[0]
        host = jax.tree.map(np.asarray, gaits)
        task = tasks[0]
        # copy c of task t starts from fold_in(keys[t], c): [tasks, copies] keys
        copy_keys = jax.vmap(lambda k: jax.vmap(lambda c: jax.random.fold_in(k, c))(jnp.arange(copies)))(
            jnp.stack(keys))
        if task.backend == "native" if exact is None else exact:
            out, pop = [], jax.tree.map(lambda x: jnp.asarray(np.broadcast_to(x, (copies,) + x.shape)), host)
            for t, ks in zip(tasks, copy_keys):  # the same copies of the gaits on every task
                fit = self.rows(t, pop, ks, jnp.float32(perturb))
                out.append(jax.tree.map(lambda x: np.ascontiguousarray(np.swapaxes(np.asarray(x), 0, 1)), fit))
            return out
        if not all(_same_but_table(task, t) for t in tasks[1:]):  # other models: one task at a time
            return [self.on_terrains([t], gaits, copies, [k], perturb, exact)[0] for t, k in zip(tasks, keys)]
        blocks = [np.arange(g0, min(g0 + self.population, g)) for g0 in range(0, g, self.population)]
        jobs = [(t, c, b) for t in range(len(tasks)) for c in range(copies) for b in range(len(blocks))]
        tables = None if _table(task) is None else jax.tree.map(lambda *xs: jnp.stack(xs), *map(_table, tasks))
        parts = []
        for j0 in range(0, len(jobs), self.runs):
            chunk = jobs[j0:j0 + self.runs]
            t_idx, c_idx, b_idx = (np.asarray(x) for x in zip(*(chunk + [chunk[-1]] * (self.runs - len(chunk)))))
            # spare rows repeat the last job
            pad = np.stack([np.resize(blocks[b], self.population) for b in b_idx])  # [runs, population]
            pop = jax.tree.map(lambda x: jnp.asarray(x[pad]), host)
            row_tables = None if tables is None else jax.tree.map(lambda x: x[t_idx], tables)
            fit = jax.tree.map(np.asarray, self.evaluate_runs(task, row_tables, pop, copy_keys[t_idx, c_idx],
                                                              jnp.float32(perturb)))
            parts += [(t, c, blocks[b], r, fit) for r, (t, c, b) in enumerate(chunk)]
        results = [jax.tree.map(lambda x: np.zeros((g, copies), x.dtype), parts[0][4]) for _ in tasks]
        for t, c, idx, r, fit in parts:
            for acc, x in zip(jax.tree.leaves(results[t]), jax.tree.leaves(fit)):
                acc[idx, c] = x[r, :len(idx)]
        return results


def _table(task: HexapodTask):
    """The MJX window's block table of ``task``, or None where it moves no blocks."""
    return task.ground.table if task.ground is not None else None


def _tables(task: HexapodTask, rows: int):
    """``task``'s block table repeated for ``rows`` program rows (None where it moves no blocks)."""
    table = _table(task)
    return None if table is None else jax.tree.map(lambda x: jnp.broadcast_to(x, (rows,) + x.shape), table)


def _same_but_table(a: HexapodTask, b: HexapodTask) -> bool:
    """Whether ``b`` is ``a`` on another terrain seed of the same size: equal but for the block table."""
    def rest(t: HexapodTask):  # the task's leaves and structure without its block table
        children, aux = t.tree_flatten()
        if t.ground is not None:
            children = (children[0], dataclasses.replace(t.ground, table=None), children[2])
        return jax.tree.flatten((children, aux))

    (la, ta), (lb, tb) = rest(a), rest(b)
    return ta == tb and all(np.shape(x) == np.shape(y) and np.array_equal(x, y) for x, y in zip(la, lb))


FINAL_GROUPS = ("source", "target_transfer", "target_scratch")  # the best gaits at the end of a run


def _split(fit: Fitness, sizes: list[int]) -> list[Fitness]:
    """The per-group parts of a fitness over concatenated groups (first axis), in order."""
    edges = np.cumsum([0, *sizes])
    host = jax.tree.map(np.asarray, fit)
    return [jax.tree.map(lambda x: x[a:b], host) for a, b in zip(edges[:-1], edges[1:])]


def fidelity_checks(groups: dict, experiment, key, other_backend: str | None = None) -> dict:
    """The second look at every group of best gaits.

    ``groups``: ``{name: (task name, Chromosome[G], ga_fitness[G])}`` with task
    name "source" or "target". Returns ``{name: {check: summary}}`` plus an
    ``"overall"`` summary of the backend and converged checks. ``other_backend``:
    the backend of the ``other_backend`` check (default: the one the run did not use). Only the final
    target gaits (:data:`FINAL_GROUPS`) go on the unseen terrains, and the ``"overall"`` summary covers the
    final gaits (all groups where there are none).

    Every group of a task is simulated from the same starts (one key per task), so each check simulates
    all groups of a task together, in one call, and splits the result: a gait's starts depend on the key
    only, so natively the numbers are those of one call per group, bit for bit. On MJX they are not: its
    arithmetic depends on the batch's shape in the last bits, which a chaotic rollout can grow into another
    outcome (docs/performance.md, "Equal only where the devices' batches compile alike"; docs/design.md,
    "The other backend's look is one draw"), so an MJX check is one draw of that noise.
    """
    cfg = experiment.config
    e = cfg.experiment
    out: dict = {}
    other = other_backend or ("native" if experiment.backend == "mjx" else "mjx")
    conv_cfg = converged_config(cfg)
    copies = e.fidelity_copies  # starts of the same-starts, other-backend and converged looks
    for task_name in dict.fromkeys(t for t, _, _ in groups.values()):
        names = [n for n, (t, _, _) in groups.items() if t == task_name]
        sizes = [int(np.asarray(groups[n][1].length).shape[0]) for n in names]
        gaits = concatenate([groups[n][1] for n in names])
        gas = {n: np.asarray(groups[n][2], float) for n in names}
        res = {n: {} for n in names}
        # one key per task: every group of a task is simulated from the same starts (common random numbers),
        # so transfer and scratch gaits compared seed by seed differ only by the gaits, as in the GA
        k = jax.random.fold_in(key, 0 if task_name == "source" else 1)
        # the run's own physics and the two other physics from the same new starts: the drop of the other
        # backend and of the converged solver against ``same_starts`` is what the simulator changes; the drop
        # of ``same_starts`` against the GA fitness is what the starts change (the GA kept lucky draws)
        k_same = jax.random.fold_in(k, 0)
        packed = experiment.packed(task_name)
        base = None
        for check, task in (("same_starts", experiment.task(task_name)),
                            ("other_backend", experiment.task(task_name, backend=other)),
                            ("converged", experiment.task(task_name, backend="native", config=conv_cfg))):
            with timed(experiment, f"fidelity_{check}_s"):
                # copy c starts from fold_in(k_same, c) in every look (a gait's starts depend on the key only),
                # so the three looks see the same starts. The run's own MJX physics goes through the run's
                # program of the population's shape (no compilation for a new number of gaits); the others
                # are one call of shape [copies, G] (natively one rollout batch)
                own_mjx = check == "same_starts" and task.backend == "mjx"
                fit = packed(task, gaits, copies, k_same, exact=not own_mjx)
                parts = _split(fit, sizes)  # host arrays [G, copies]
            totals = [f.total.mean(1) for f in parts]
            for n, f, total in zip(names, parts, totals):
                res[n][check] = {**_summary(gas[n], total, f.failures.sum(1),
                                            len(gas[n]) * copies * cfg.fitness.samples),
                                 "causes": _causes(f), "backend": task.backend, "starts": copies}
            if base is None:
                base = totals
                continue
            for n, b, total in zip(names, base, totals):
                vs = relative_drop(b, total)
                res[n][check].update(vs_same_starts={"drop": [float(x) for x in vs], **drop_stats(vs)},
                                     timestep=task.config.control.timestep,
                                     solver_iterations=task.config.control.solver_iterations)
        with timed(experiment, "fidelity_fresh_starts_s"):
            fresh_all = packed(experiment.task(task_name), gaits, e.fidelity_starts, jax.random.fold_in(k, 2))
        for n, fresh in zip(names, _split(fresh_all, sizes)):
            res[n]["fresh_starts"] = {**_summary(gas[n], fresh.total.mean(1), fresh.failures.sum(1),
                                                 fresh.total.size * cfg.fitness.samples, fresh.distance.mean(1),
                                                 cfg),
                                      "causes": _causes(fresh), "starts": e.fidelity_starts}
        final = [i for i, n in enumerate(names) if n in FINAL_GROUPS]
        if task_name == "target" and final and e.generalisation_terrains > 0:
            unseen = concatenate([groups[names[i]][1] for i in final])
            seeds = terrain_seeds(cfg)
            with timed(experiment, "fidelity_unseen_terrains_s"):  # every terrain's rows in the same calls
                rows = [_split(f, [sizes[i] for i in final]) for f in packed.on_terrains(
                    [experiment.task("target", terrain_seed=ts) for ts in seeds], unseen, e.fidelity_starts,
                    [jax.random.fold_in(k, 10 + j) for j in range(len(seeds))])]
            for m, i in enumerate(final):
                n, per = names[i], [r[m] for r in rows]  # this group on every unseen terrain
                total = np.stack([r.total.mean(1) for r in per], 1)  # [G, terrains]
                fails = np.stack([r.failures.sum(1) for r in per], 1)
                res[n]["unseen_terrains"] = {
                    **_summary(gas[n], total.mean(1), fails.sum(1), total.size * e.fidelity_starts * cfg.fitness.samples),
                    "per_terrain": total.tolist(), "terrain_seeds": terrain_seeds(cfg),
                    "causes": {c: int(sum(np.sum(getattr(r, c)) for r in per)) for c in CAUSES}}
        out.update(res)
    out = {n: out[n] for n in groups}  # the groups' order
    final = [n for n in out if n in FINAL_GROUPS] or list(out)
    drops = np.concatenate([np.asarray(out[n][c]["drop"]) for n in final for c in ("other_backend", "converged")])
    fails = sum(out[n][c]["failed_gaits"] for n in final for c in ("other_backend", "converged"))
    sim = np.concatenate([np.asarray(out[n][c]["vs_same_starts"]["drop"]) for n in final
                          for c in ("other_backend", "converged")])
    out["overall"] = {**drop_stats(drops), "failed_gaits": int(fails), "checks": ["other_backend", "converged"],
                      **drop_stats(sim, "simulator_")}
    return out


def terrain_seeds(config: Config) -> list[int]:
    e = config.experiment
    return [e.terrain_seed + 1 + i for i in range(e.generalisation_terrains)]


def generalisation(experiment, gaits: Chromosome, key) -> np.ndarray:
    """Fitness ``[G, terrains]`` of target gaits on the unseen terrains (``fidelity_starts`` perturbed starts)."""
    e = experiment.config.experiment
    packed = experiment.packed("target")
    seeds = terrain_seeds(experiment.config)
    rows = packed.on_terrains([experiment.task("target", terrain_seed=ts) for ts in seeds], gaits, e.fidelity_starts,
                              [jax.random.fold_in(key, j) for j in range(len(seeds))])
    return np.stack([r.total.mean(1) for r in rows], 1)


@dataclasses.dataclass
class VideoRollout:
    """One recorded rollout: ``qpos[R, nq]`` frames every ``record_every`` steps, its torso path and fitness."""

    task: HexapodTask
    qpos: np.ndarray
    body_pos: np.ndarray
    fitness: float
    failed: bool
    causes: dict


def video_rollout(task: HexapodTask, gait: Chromosome) -> VideoRollout:
    """The unperturbed rollout of ``gait`` on a native task, states recorded (the video shows exactly it)."""
    traj, per = task.trajectories(jax.tree.map(lambda x: x[None], gait), samples=1, record_qpos=True)
    causes = {c: int(np.asarray(getattr(per, c))[0, 0]) for c in CAUSES}
    return VideoRollout(task, np.asarray(traj.qpos[0, 0]), np.asarray(traj.body_pos[0, 0]),
                        float(np.asarray(per.total)[0, 0]), bool(sum(causes.values())), causes)


def best_gaits(experiment) -> dict:
    """``{name: (task name, Chromosome[G], GA fitness[G])}``: each seed's best source gait (best trial),
    each target run's best gait (transfer runs then scratch runs)."""
    cfg = experiment.config
    e = cfg.experiment
    out = {}
    src = experiment.states["source"]
    fit = np.asarray(src.fitness).max(-1).reshape(e.seeds, e.source_trials)
    trial = fit.argmax(1)
    best = experiment.best_of("source")
    idx = np.arange(e.seeds) * e.source_trials + trial
    out["source"] = ("source", jax.tree.map(lambda x: x[idx], best), fit.max(1))
    if experiment.states["target"] is not None:
        tbest = experiment.best_of("target")
        tfit = np.asarray(experiment.states["target"].fitness).max(-1)
        s = e.seeds
        out["target_transfer"] = ("target", jax.tree.map(lambda x: x[:s], tbest), tfit[:s])
        out["target_scratch"] = ("target", jax.tree.map(lambda x: x[s:], tbest), tfit[s:])
    return out


class SelectionSet(NamedTuple):
    """The validation's candidates simulated on its selection starts (:func:`selection_set`)."""

    ga_fitness: np.ndarray  # [R, P]: the GA's estimates of the final target populations
    order: np.ndarray  # [R, k]: each run's candidates, population indices in GA rank order
    population: Chromosome  # the final populations [R, P] (host arrays)
    task: HexapodTask  # the simulator of the validation (experiment.validation_backend)
    packed: PackedEvaluator
    fitness: Fitness  # [R k, validation_starts]: the candidates (run-major, GA rank order) on the selection starts

    def pick(self, rank) -> Chromosome:
        """Each run's candidate of GA rank ``rank[R]`` (0 = the GA's best), ``Chromosome[R]``."""
        r = self.order.shape[0]
        idx = self.order[np.arange(r), np.asarray(rank)]
        return jax.tree.map(lambda x: x[np.arange(r), idx], self.population)


def validation_key(config: Config):
    """The validation's key: ``fold_in(report_key, 3)``; its selection starts fold 0, its scoring starts 1."""
    return jax.random.fold_in(report_key(config), 3)


def selection_set(experiment, key) -> SelectionSet:
    """The ``experiment.validation_candidates`` best individuals of each final target population (by GA
    fitness) simulated from ``experiment.validation_starts`` fresh starts (key ``fold_in(key, 0)``, common to
    all candidates), on ``experiment.validation_backend``: the first half of :func:`validate`."""
    e = experiment.config.experiment
    state = experiment.states["target"]
    fit = np.asarray(state.fitness)
    r, k = fit.shape[0], e.validation_candidates  # config.validate: k <= population
    order = np.argsort(-fit, axis=1, kind="stable")[:, :k]
    pop = jax.tree.map(np.asarray, state.population)
    rows = np.repeat(np.arange(r), k)
    candidates = jax.tree.map(lambda x: x[rows, order.reshape(-1)], pop)  # Chromosome[R k]
    task = experiment.task("target", backend=None if e.validation_backend == "run" else e.validation_backend)
    packed = experiment.packed("target")
    selection = packed(task, candidates, e.validation_starts, jax.random.fold_in(key, 0))
    return SelectionSet(fit, order, pop, task, packed, selection)


def validate(experiment, key) -> tuple[dict, dict]:
    """Each target run's best gait chosen, and scored, on fresh starts instead of by its GA fitness.

    The GA's best individual is the one whose ``fitness.samples`` draws went best among thousands: on rough
    ground its GA fitness stands about 1.5 standard deviations of its own estimate above its mean (the
    winner's curse; ``benchmarks/start_luck.py``). Here the ``experiment.validation_candidates`` best
    individuals of each final population (by GA fitness) are evaluated from ``experiment.validation_starts``
    fresh starts each (the selection set, common to all candidates); the best of them on that set is the
    run's best gait, and ``validation_starts`` other fresh starts score it (the scoring set). The score is
    the fitness reported for the gait: chosen on one set of starts and scored on another, it carries no
    selection of its own. Simulates on ``experiment.validation_backend`` ("native" by default: bit for bit
    the same record on any machine, whatever else the batch holds; "run": the run's backend, with its
    packed program).

    Returns ``(groups, record)``: ``groups`` = ``{"target_transfer" | "target_scratch": ("target",
    Chromosome[S], scored fitness[S])}``; ``record`` per group: the chosen gait's GA fitness (``ga``), its
    score (``fitness``), its GA rank among the candidates (``rank``, 0 = the GA's best), the GA's best's GA
    fitness and its mean on the selection set (``ga_best``, ``ga_best_selection``) and the relative drop
    between them (``ga_best_drop``: what the GA's best loses on fresh starts), the scoring set's failed
    rollouts; ``candidates``, ``starts``, ``backend``.
    """
    cfg = experiment.config
    e = cfg.experiment
    c = selection_set(experiment, key)
    fit, order = c.ga_fitness, c.order
    r, k = order.shape
    sel = c.fitness.total.mean(1).reshape(r, k)
    rank = sel.argmax(1)
    idx = order[np.arange(r), rank]
    chosen = c.pick(rank)
    scoring = c.packed(c.task, chosen, e.validation_starts, jax.random.fold_in(key, 1))
    score = scoring.total.mean(1)
    s = e.seeds
    groups, record = {}, {"candidates": int(k), "starts": int(e.validation_starts),
                          "rollouts_per_gait": int(e.validation_starts * cfg.fitness.samples),
                          "backend": c.task.backend}
    for name, sl in (("target_transfer", slice(0, s)), ("target_scratch", slice(s, 2 * s))):
        groups[name] = ("target", jax.tree.map(lambda x: x[sl], chosen), score[sl])
        ga_best, ga_best_sel = fit[sl].max(1), sel[sl, 0]  # candidate 0 is the GA's best
        drop = relative_drop(ga_best, ga_best_sel)
        record[name] = {"ga": fit[np.arange(r), idx][sl].tolist(), "fitness": score[sl].tolist(),
                        "selection": sel[sl, :].tolist(), "rank": rank[sl].tolist(),
                        "ga_best": ga_best.tolist(), "ga_best_selection": ga_best_sel.tolist(),
                        "ga_best_drop": drop.tolist(), "median_ga_best_drop": float(np.median(drop)),
                        "failed_rollouts": np.asarray(scoring.failures)[sl].sum(1).astype(int).tolist(),
                        "causes": _causes(jax.tree.map(lambda x: x[sl], scoring))}
    return groups, record


def initial_best(experiment, features=None, recorded=None) -> tuple[dict, dict]:
    """The best gait of each target run's initial population, the gaits the jumpstart compares.

    Rebuilds and evaluates generation 0 again (:meth:`~mjx_hexapod.pipeline.Experiment.initial_evaluation`,
    from ``features``, default the run's). Returns ``(groups, check)``: ``groups`` = ``{"initial_transfer" |
    "initial_scratch": ("target", Chromosome[S], GA fitness[S])}``, the GA fitness being ``recorded``
    (default: the run's generation-0 history) where there is one, else this evaluation; ``check`` = this evaluation's
    best per run (``evaluated``, transfer runs first) and how far it lies from the record (0 when the run's
    own backend reproduces it).
    """
    s = experiment.config.experiment.seeds
    _, pop, fit = experiment.initial_evaluation("target", features)
    total = np.asarray(fit.total)  # [2 S, P]
    best = jax.tree.map(lambda x: np.asarray(x)[np.arange(2 * s), total.argmax(1)], pop)
    fmax = total.max(1)
    if recorded is None and experiment.history.get("target") is not None:
        recorded = experiment.history["target"]["best"][0]
    check = {"backend": experiment.backend, "evaluated": fmax.tolist()}
    if recorded is not None:
        recorded = np.asarray(recorded, float)
        diff = np.abs(fmax - recorded)
        check.update(recorded=recorded.tolist(), max_abs_difference=float(diff.max()),
                     same_best=bool(diff.max() <= 1e-5 * max(1.0, float(np.abs(fmax).max()))))
    ga = fmax if recorded is None else recorded
    take = lambda sl: jax.tree.map(lambda x: x[sl], best)
    groups = {"initial_transfer": ("target", take(slice(0, s)), ga[:s]),
              "initial_scratch": ("target", take(slice(s, 2 * s)), ga[s:])}
    return groups, check


def report_key(config: Config):
    """The key of a run's report simulations (validation :func:`validation_key`, fidelity ``fold_in(., 1)``)."""
    return jax.random.fold_in(jax.random.key(config.experiment.terrain_seed), 99)


def evaluate_run(experiment, keep=None) -> dict:
    """Every simulation the report needs, after the search: returns a dict of plain arrays and records.
    ``keep``: a folder where each finished part is kept for a resumed run (:func:`kept_part`); None keeps none."""
    cfg = experiment.config
    e = cfg.experiment
    key = report_key(cfg)
    fingerprint = run_fingerprint(experiment) if keep is not None else ""

    def part(name, compute):
        return kept_part(keep, name, fingerprint, compute, experiment)

    groups = best_gaits(experiment)
    record = None
    if "target" in experiment.tasks and experiment.states.get("target") is not None and e.validation_starts > 0:
        def validation():
            with timed(experiment, "validation_s"):
                return validate(experiment, validation_key(cfg))
        validated, record = part("validation", validation)
        groups.update(validated)
    out = {"best": {n: (t, jax.tree.map(np.asarray, g), np.asarray(f)) for n, (t, g, f) in groups.items()}}
    if record is not None:
        out["validation"] = record
    if "target" in experiment.tasks and experiment.features is not None:
        out["features"] = np.asarray(experiment.features)
    if e.fidelity:
        looked = dict(groups)
        if "features" in out:
            def initial_look():
                with timed(experiment, "initial_check_s"):
                    return initial_best(experiment)
            initial, out["initial_check"] = part("initial_check", initial_look)
            looked.update(initial)
        out["fidelity"] = part("fidelity", lambda: fidelity_checks(looked, experiment, jax.random.fold_in(key, 1)))
    if "target" in experiment.tasks and e.generalisation_terrains > 0:
        fid = out.get("fidelity")
        if fid is not None:
            out["generalisation"] = {n: np.asarray(fid[n]["unseen_terrains"]["per_terrain"])
                                     for n in ("target_transfer", "target_scratch")}
        else:
            both = concatenate([groups["target_transfer"][1], groups["target_scratch"][1]])
            g = part("generalisation", lambda: generalisation(experiment, both, jax.random.fold_in(key, 2)))
            out["generalisation"] = {"target_transfer": g[:e.seeds], "target_scratch": g[e.seeds:]}
    if e.video:
        out["videos"] = video_rollouts(experiment, groups)
    return out


def video_choice(groups: dict, every: bool = False) -> list:
    """``[(name, group, seed index)]``: the gaits a run's videos show, from :func:`best_gaits`' groups (or
    :func:`results_groups`'): the source gait of the highest reported fitness, and the target gait of the
    highest over both conditions (named by its condition); ``every``: each gait of each final group, named
    ``GROUP_seedI``."""
    if every:
        return [(f"{g}_seed{i}", g, i) for g in FINAL_GROUPS if g in groups
                for i in range(len(np.asarray(groups[g][2])))]
    chosen = []
    if "source" in groups:
        chosen.append(("source", "source", int(np.argmax(np.asarray(groups["source"][2], float)))))
    if "target_transfer" in groups and "target_scratch" in groups:
        seeds = len(np.asarray(groups["target_transfer"][2]))
        both = np.concatenate([np.asarray(groups[n][2], float) for n in ("target_transfer", "target_scratch")])
        i = int(np.argmax(both))
        name = "target_transfer" if i < seeds else "target_scratch"
        chosen.append((name, name, i % seeds))
    return chosen


def video_rollouts(experiment, groups: dict, every: bool = False) -> dict:
    """``{name: (seed index, reported fitness, VideoRollout)}`` of the gaits :func:`video_choice` picks,
    each on its task's native backend."""
    out = {}
    for name, group, i in video_choice(groups, every):
        task_name, gaits, fit = groups[group]
        gait = jax.tree.map(lambda x: x[i], gaits)
        out[name] = (i, float(np.asarray(fit, float)[i]),
                     video_rollout(experiment.task(task_name, backend="native"), gait))
    return out


def results_groups(res: dict) -> dict:
    """``{name: (task name, Chromosome[G], reported fitness[G])}`` of a finished run's ``results.json``
    (``best_gaits``): the groups :func:`best_gaits` made, read back; the reported fitness is the validated
    score where the run validated its final target gaits, else the GA fitness."""
    from mjx_hexapod.analysis import gaits_from_records

    return {name: ("source" if name == "source" else "target", jax.tree.map(jnp.asarray, gaits_from_records(rec)),
                   rec.get("fitness", rec["ga_fitness"]))
            for name, rec in res.get("best_gaits", {}).items()}
