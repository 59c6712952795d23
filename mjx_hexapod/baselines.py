"""Baselines at equal evaluations: evosax strategies through :class:`HexapodTask`, beside MGG.

Every method gets the same task (flat source or rough target), the same
fitness (Eq. 2, ``fitness.samples`` rollouts), the same number of
evaluations per run and the same runs. MGG searches the variable-length
chromosomes of the paper; the evosax strategies search a fixed genome of
``postures`` postures, 18 numbers in [0, 1] each mapped to Table I
(:meth:`HexapodTask.from_vector`), the setting of a fixed-length optimiser.
A strategy with population ``lambda`` runs ``budget // lambda`` generations
(``lambda`` = MGG's children per generation by default, so a generation
costs the same).

evosax is an optional extra (``pip install -e ".[baselines]"``): it is
imported only when a strategy runs.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import evolution, pipeline
from mjx_hexapod.config import Config
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.task import HexapodTask, mean_over_keys

STRATEGIES = ("CMA_ES", "SimpleGA", "Open_ES")


def budget(config: Config) -> int:
    """Evaluations of one MGG run: the initial population plus every generation's children."""
    g = config.mgg
    return g.population + config.experiment.generations * g.families * (g.offspring + 2 * g.reevaluate)


def _evosax(name: str, population: int, dims: int):
    try:
        from evosax import algorithms
    except ImportError as err:  # pragma: no cover - depends on the extra
        raise ImportError("the baselines need evosax: pip install -e \".[baselines]\"") from err
    cls = getattr(algorithms, name)
    return cls(population_size=population, solution=jnp.zeros(dims))


def run_evosax(name: str, task: HexapodTask, keys, evaluations: int, population: int, postures: int = 3):
    """``best[R, G + 1]`` (best fitness so far after each generation) and evaluations ``[G + 1]``.

    ``keys [R]``: one run each. Fitness is maximised (evosax minimises ``-f``).
    """
    dims = postures * 18
    strategy = _evosax(name, population, dims)
    params = strategy.default_params
    if name == "CMA_ES":
        params = params.replace(std_init=jnp.asarray(0.25))
    elif name == "Open_ES":
        params = params.replace(std_init=jnp.asarray(0.1)) if hasattr(params, "std_init") else params
    first = population if name == "SimpleGA" else 1  # evaluations before the first generation
    gens = max(1, (evaluations - first) // population)

    def fitness(x, key):
        return task.evaluate(task.from_vector(x, postures), key).total

    def one_run(key):
        k_init, k_pop, k_loop = jax.random.split(key, 3)
        if name == "SimpleGA":
            pop = jax.random.uniform(k_pop, (population, dims))
            fit0 = fitness(pop, jax.random.fold_in(k_pop, 1))
            state = strategy.init(k_init, pop, -fit0, params)
        else:
            fit0 = fitness(jnp.full((1, dims), 0.5), jax.random.fold_in(k_pop, 1))
            state = strategy.init(k_init, jnp.full((dims,), 0.5), params)
        best0 = jnp.max(fit0)
        x0 = pop[jnp.argmax(fit0)] if name == "SimpleGA" else jnp.full((dims,), 0.5)

        def step(carry, k):
            state, best, best_x = carry
            k_ask, k_eval, k_tell = jax.random.split(k, 3)
            x, state = strategy.ask(k_ask, state, params)
            clipped = jnp.clip(x, 0.0, 1.0)  # what is simulated; the strategy is told about its own x
            f = fitness(clipped, k_eval)
            state, _ = strategy.tell(k_tell, x, -f, state, params)
            better = jnp.max(f) > best
            best_x = jnp.where(better, clipped[jnp.argmax(f)], best_x)
            best = jnp.maximum(best, jnp.max(f))
            return (state, best, best_x), best

        (_, _, best_x), curve = jax.lax.scan(step, (state, best0, x0), jax.random.split(k_loop, gens))
        return jnp.concatenate([best0[None], curve]), best_x

    curves, best_x = jax.jit(jax.vmap(one_run))(keys)
    evals = np.concatenate([[first], first + population * np.arange(1, gens + 1)])
    return np.asarray(curves), evals, task.from_vector(best_x, postures)


def second_look(task: HexapodTask, best: Chromosome, starts: int = 8, seed: int = 99) -> np.ndarray:
    """Fitness ``[R]`` of each run's best solution re-evaluated from ``starts`` x ``fitness.samples`` new starts
    (mean): the best seen so far is a maximum over noisy evaluations, this is what the gait is worth."""
    return np.asarray(mean_over_keys(task, best, jax.random.split(jax.random.key(seed), starts)))


def reference_task(task: HexapodTask) -> HexapodTask:
    """``task`` natively with the fidelity check's converged solver at half the timestep
    (:func:`evaluation.converged_config`): the reference physics a baseline's best must survive."""
    from mjx_hexapod.evaluation import converged_config

    return HexapodTask(task.terrain, task.seed, converged_config(task.config), "native")


def solutions(best: Chromosome) -> dict:
    """Each run's best solution as plain lists (postures [R, P, 18] in rad, length [R]), kept in baselines.json."""
    return {"postures": np.asarray(best.postures).tolist(), "length": np.asarray(best.length).tolist()}


def run_mgg(task: HexapodTask, keys, config: Config):
    """MGG from scratch on ``task`` (no transfer): best seen so far ``[R, G + 1]`` and evaluations ``[G + 1]``
    (re-evaluated parents included)."""
    init = jax.jit(lambda k, t: evolution.init_runs(k, t.evaluate, config))(keys, task)
    params = evolution.make_strategy(config).default_params
    g = config.experiment.generations
    final, st = jax.jit(lambda s, t, p: evolution.run_block(s, t.evaluate, p, g, config))(init, task, params)
    best = np.concatenate([np.asarray(init.fitness).max(-1)[None], np.asarray(st.best)], 0)  # [G + 1, R]
    best = np.maximum.accumulate(best, 0)  # best seen so far, as for the evosax strategies
    evals = np.concatenate([[config.mgg.population], np.asarray(st.evaluations)[:, 0]])
    return best.T, evals, evolution.best_individuals(final)


def compare(config: Config, strategies=STRATEGIES, tasks=("source", "target"), backend: str = "auto",
            postures: int = 3, log=print, partial=None) -> dict:
    """Every strategy and MGG on each task at MGG's evaluation budget; returns curves and a summary.

    ``partial(out)``, if given, is called with the results so far after every method (a long run that is
    stopped keeps what it finished)."""

    e = config.experiment
    n = e.seeds * e.source_trials
    out = {"budget": budget(config), "runs": n, "postures": postures, "tasks": {}}
    lam = evolution.make_strategy(config).num_children  # evaluations of one MGG generation
    for name in tasks:
        task = HexapodTask("flat" if name == "source" else "rough", e.terrain_seed, config, backend)
        reference = reference_task(task)
        keys = pipeline.source_keys(config) if name == "source" else jax.random.split(jax.random.key(7), n)
        rows = out["tasks"][name] = {}
        searches = {"MGG": lambda: run_mgg(task, keys, config)}
        searches.update({s: (lambda s=s: run_evosax(s, task, keys, budget(config), max(lam, 4), postures))
                         for s in strategies})
        for method, search in searches.items():
            t0 = time.time()
            best, evals, sol = search()
            rows[method] = _row(best, evals, time.time() - t0, task, reference, sol)
            r = rows[method]
            log(f"{name}: {method:<9} final best {r['final']['mean']:.3f} [{r['final']['ci95'][0]:.3f}, "
                f"{r['final']['ci95'][1]:.3f}], re-evaluated {r['final_second_look']['mean']:.3f}, converged "
                f"solver {r['final_converged_look']['mean']:.3f} at {r['evaluations'][-1]} evaluations "
                f"({r['seconds']:.0f} s)")
            if partial is not None:
                partial(out)
    return out


def _row(best, evals, seconds: float, task: HexapodTask, reference: HexapodTask, sol: Chromosome) -> dict:
    """One method's record: curves, its best solutions and their second looks (run's physics from 8 x E
    new starts; the reference physics from 2 x E), each with its summary over runs."""
    from mjx_hexapod import metrics

    again, conv = second_look(task, sol), second_look(reference, sol, starts=2, seed=98)
    return {"best": best.tolist(), "evaluations": evals.tolist(), "seconds": seconds,
            "second_look": again.tolist(), "converged_look": conv.tolist(), "solutions": solutions(sol),
            "final": metrics.summary(best[:, -1]), "final_second_look": metrics.summary(again),
            "final_converged_look": metrics.summary(conv)}


def merge(parts: list[dict]) -> dict:
    """Results of separate calls of the same comparison (e.g. ``--tasks source`` and ``--tasks target``, run
    one after the other on a machine with a time limit per command) as one result.

    The parts must agree on everything but their tasks: budget, runs, postures and the whole config;
    a task may appear in one part only. A disagreement raises ``ValueError`` naming the field."""
    if not parts:
        raise ValueError("merge: no results given")
    first = parts[0]
    out = {k: v for k, v in first.items() if k != "tasks"}
    out["tasks"] = {}
    for i, part in enumerate(parts):
        for key in ("budget", "runs", "postures", "config"):
            if part.get(key) != first.get(key):
                detail = "" if key == "config" else f": {part.get(key)!r} against {first.get(key)!r}"
                raise ValueError(f"merge: part {i} differs from part 0 in {key!r}{detail}; only results of the "
                                 "same comparison (same config, seeds, budget and genome) can be merged")
        for task, rows in part["tasks"].items():
            if task in out["tasks"]:
                raise ValueError(f"merge: task {task!r} is in more than one part (part {i}); each task once")
            out["tasks"][task] = rows
    return out


def table(res: dict) -> str:
    lines = [f"| task | method | best seen f (mean, 95% CI over {res['runs']} runs) | that solution re-evaluated "
             "from 8 x E new starts | and natively with the converged solver at dt/2 (2 x E new starts) "
             "| evaluations |", "|---|---|---|---|---|---:|"]
    cell = lambda g: f"{g['mean']:.3f} [{g['ci95'][0]:.3f}, {g['ci95'][1]:.3f}]" if g else "-"
    for task, rows in res["tasks"].items():
        for s, r in rows.items():
            lines.append(f"| {task} | {s} | {cell(r['final'])} | {cell(r.get('final_second_look'))} | "
                         f"{cell(r.get('final_converged_look'))} | {r['evaluations'][-1]} |")
    return "\n".join(lines)


def figure(res: dict):
    from mjx_hexapod import viz

    plt = viz._plt()
    fig, axes = plt.subplots(1, len(res["tasks"]), figsize=(6 * len(res["tasks"]), 4), squeeze=False)
    for ax, (task, rows) in zip(axes[0], res["tasks"].items()):
        for s, r in rows.items():
            viz._curve(ax, np.asarray(r["evaluations"]), np.asarray(r["best"]), s)
        ax.set(xlabel="evaluations", ylabel="best fitness so far", title=f"{task} task")
        ax.legend(fontsize=8)
        viz._note(ax, res["runs"])
    fig.tight_layout()
    return fig
