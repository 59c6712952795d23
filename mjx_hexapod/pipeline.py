"""The paper's experiment as a pipeline: source task, transfer, target task, evaluation, in compiled blocks.

Stages (each a function over states, :mod:`mjx_hexapod.evolution`):

1. **source**: ``seeds x source_trials`` MGG runs on flat ground;
2. **transfer**: the features of every run's best gait (or the tripod's,
   ``transfer.source="tripod"``);
3. **target**: per seed, a run from the transferred population and a run
   from scratch on rough ground, paired (the same random individuals);
4. **evaluation** (:mod:`mjx_hexapod.evaluation`): the best gaits
   re-evaluated (fidelity), on unseen terrains, and the rollouts shown in
   the videos;
5. **analysis** (:mod:`mjx_hexapod.analysis`, pure) and **writers**
   (:mod:`mjx_hexapod.writers`: results.json, figures, tables, videos).

:class:`Experiment` drives them over a :class:`~mjx_hexapod.store.RunStore`:
every task advances all its runs together in compiled chunks of
generations (one ``lax.scan`` each, the task passed in as an argument);
between chunks Python only draws the progress bar, and at block ends
writes a metrics row and a checkpoint. Keys derive from the seed index and
the generation, so a resumed run continues bit-identically.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import evolution, parallel, rollout
from mjx_hexapod import features as feat
from mjx_hexapod.config import Config
from mjx_hexapod.fitness import CAUSES
from mjx_hexapod.gaits import tripod_gait
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.programs import StoredProgram
from mjx_hexapod.operators import init_population
from mjx_hexapod.store import RunFolderError, RunStore
from mjx_hexapod.task import HexapodTask, mjx_impl_note, resolve_backend, resolve_mjx_impl
from mjx_hexapod.transfer import initial_population

TASKS = ("source", "target")


class Interrupted(RuntimeError):
    """SIGINT arrived; the current chunk finished and a checkpoint was saved. ``stopped`` says where
    (``"interrupted at <task> generation <n>; checkpoint saved."``); the message adds how to resume the run."""

    def __init__(self, stopped: str, resume: str = ""):
        super().__init__(f"{stopped} {resume}".strip())
        self.stopped = stopped


def enable_compilation_cache() -> str | None:
    """Use JAX's persistent compilation cache, so a repeated or resumed run skips most compilation.

    Folder: ``$MJX_HEXAPOD_CACHE`` (empty: off), else ``~/.cache/mjx_hexapod/jax``. Programs with host
    callbacks (the native simulator's) are not cached by JAX; MJX programs are. MuJoCo Warp's compiled
    kernels (``control.mjx_impl="warp"``) go in its ``warp/`` subfolder, beside the kept traces
    (``exported/``), so that one folder holds what a repeated run reuses; unless ``WARP_CACHE_PATH``
    names Warp's own, or Warp was started before (then it keeps its folder, by default
    ``~/.cache/warp``).
    """
    import os

    path = os.environ.get("MJX_HEXAPOD_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "mjx_hexapod", "jax"))
    if not path:
        return None
    if jax.config.jax_compilation_cache_dir is None:
        jax.config.update("jax_compilation_cache_dir", path)
        # every program, not only those over 1 s: a run also compiles some 370 small ones (eager ops, keys),
        # 20-30 s together on 2 CPU cores, that a repeated run would otherwise compile again
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    folder = jax.config.jax_compilation_cache_dir
    rollout.use_warp_kernel_cache(os.path.join(folder, "warp"))
    return folder


# ------------------------------------------------------------------ pure stages


def source_keys(config: Config) -> jax.Array:
    """``[seeds * source_trials]`` keys: seed ``s``, trial ``t`` at index ``s * trials + t``."""
    e = config.experiment
    return jnp.stack([jax.random.fold_in(jax.random.fold_in(jax.random.key(s), 1), t)
                      for s in range(e.seeds) for t in range(e.source_trials)])


def target_keys(config: Config) -> jax.Array:
    """``[seeds]`` keys, shared by the transfer and scratch runs of a seed (paired design)."""
    return jnp.stack([jax.random.fold_in(jax.random.key(s), 2) for s in range(config.experiment.seeds)])


def n_runs(task: str, config: Config) -> int:
    e = config.experiment
    return e.seeds * e.source_trials if task == "source" else 2 * e.seeds


def source_populations(config: Config):
    """``(keys [R], populations None)``: source runs start from random populations."""
    return source_keys(config), None


def target_populations(features, config: Config):
    """``(keys [2 * seeds], Chromosome[2 * seeds, P])``: transferred runs first, then scratch runs.

    ``features [seeds, trials, F]``. A seed's two runs share their key and
    their random individuals; the transfer run has ``n_transfer`` of them
    replaced by transferred ones.
    """
    keys = target_keys(config)
    k_pop = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
    f = jnp.asarray(features)
    transfer_pop = jax.vmap(lambda fs, k: initial_population(fs, k, config))(f, k_pop)
    scratch_pop = jax.vmap(lambda k: init_population(k, config))(k_pop)
    pop = jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), transfer_pop, scratch_pop)
    return jnp.concatenate([keys, keys], 0), pop


def knowledge_features(best_source: Chromosome, config: Config):
    """Features ``[seeds, trials, F]`` of the best source gaits (``transfer.source="ga"``) or of the tripod."""
    e = config.experiment
    if config.transfer.source == "tripod":
        one = feat.gait_features(tripod_gait(config), config)
        return jnp.broadcast_to(one, (e.seeds, e.source_trials, one.shape[0]))
    return feat.batch_features(best_source, config).reshape(e.seeds, e.source_trials, -1)


def history_template(task: str, config: Config, generations: int, runs: int | None = None) -> dict:
    """Shapes of a task's history (one row per generation, generation 0 included), from ``jax.eval_shape``;
    ``runs`` (default :func:`n_runs`) for a part of the task's runs."""
    r = n_runs(task, config) if runs is None else runs

    def one(pop):
        st = jax.eval_shape(lambda: _state_template(config, r))
        return evolution.stats(dataclasses.replace(st, mgg=dataclasses.replace(st.mgg, population=pop)),
                               jnp.zeros((r, len(CAUSES)), jnp.int32), 0, config)

    st = jax.eval_shape(one, population_template(config, r))
    return {k: jax.ShapeDtypeStruct((generations + 1,) + v.shape, v.dtype) for k, v in vars(st).items()}


def population_template(config: Config, runs: int) -> Chromosome:
    """Shapes of ``runs`` populations, ``Chromosome[runs, population]`` of ``jax.ShapeDtypeStruct``s."""
    p = config.mgg.population
    return Chromosome(jax.ShapeDtypeStruct((runs, p, config.mgg.padded_postures, 18), jnp.float32),
                      jax.ShapeDtypeStruct((runs, p), jnp.int32))


def _state_template(config: Config, r: int):
    strategy = evolution.make_strategy(config)
    pop = jax.vmap(lambda k: init_population(k, config))(jax.random.split(jax.random.key(0), r))
    fit = jnp.zeros((r, config.mgg.population), jnp.float32)
    mgg = jax.vmap(lambda p, f: strategy.init(None, p, f))(pop, fit)
    return evolution.RunsState(mgg=mgg, key=evolution.run_keys(jax.random.split(jax.random.key(0), r)),
                               failures=jnp.zeros((r, len(CAUSES)), jnp.int32))


def state_template(task: str, config: Config, runs: int | None = None):
    """Shapes of a task's :class:`~mjx_hexapod.evolution.RunsState`, from ``jax.eval_shape``; ``runs``
    (default :func:`n_runs`) for a part of the task's runs."""
    return jax.eval_shape(lambda: _state_template(config, n_runs(task, config) if runs is None else runs))


def _runs_slice(tree, start: int, stop: int | None = None):
    """Runs ``start:stop`` of every leaf of a state (leaves ``[R, ...]``)."""
    return jax.tree.map(lambda a: a[start:stop], tree)


def _runs_concat(a, b):
    return jax.tree.map(lambda x, y: jnp.concatenate([jnp.asarray(x), jnp.asarray(y)], 0), a, b)


def _checkpoint_from_primary(found, templates):
    """Process 0's ``(step, tree)`` (or None) from :meth:`RunStore.restore_latest` in every process, the
    tree shaped as the one of ``templates`` it was read with; ``found`` itself with one process."""
    if jax.process_count() == 1:
        return found
    which = -1 if found is None else next(i for i, t in enumerate(templates)
                                          if jax.tree.structure(t) == jax.tree.structure(found[1]))
    step, which = (int(x) for x in parallel.from_primary(np.asarray([found[0] if found else -1, which])))
    if which < 0:
        return None
    zeros = jax.tree.map(lambda t: np.zeros(t.shape, t.dtype), templates[which])
    return step, parallel.from_primary(jax.tree.map(np.asarray, found[1]) if found else zeros)


def check_processes(config: Config, backend: str, tasks, shared_scratch: bool = False,
                    n: int | None = None) -> None:
    """With ``n`` processes (default: those joined by :func:`mjx_hexapod.parallel.initialize`): the MJX
    backend (the native one does not split runs over devices; ``"auto"`` passes, it is resolved later),
    and every task's runs split evenly over the processes; :class:`RunFolderError` naming the fields.
    Nothing to check with one process."""
    n = jax.process_count() if n is None else n
    if n == 1:
        return
    if backend not in ("mjx", "auto"):
        raise RunFolderError(f"--num-processes={n}: several processes split the runs over their devices "
                             f"on the mjx backend only, not {backend!r} (use --backend mjx)")
    e = config.experiment
    runs = {"source": (n_runs("source", config), "experiment.seeds x experiment.source_trials"),
            "target": (e.seeds, "experiment.seeds") if shared_scratch else
            (n_runs("target", config), "2 x experiment.seeds")}
    for t in tasks:
        r, named = runs[t]
        if r % n:
            raise RunFolderError(f"--num-processes={n}: the {t} task's {r} runs ({named}) do not split "
                                 f"evenly over {n} processes")


def prefetch_wanted() -> bool:
    """Whether :meth:`Experiment.prefetch` runs: ``MJX_HEXAPOD_PREFETCH=1`` on, ``0`` off, unset on where JAX's
    default backend is a GPU and off elsewhere, on both implementations. On one H100, whose host cores are
    free while the device works, the threads took 10.1 s off a paper-shaped repeat in a first look and 7.8 s
    on average in three more, alternated (the compilation the run waited for 4.3-4.5 s instead of 11.8-12.7 s),
    and 48 s off a first run in one look (docs/performance.md, "Making the programs ready in threads"); on a
    2-core CPU they take the cores the simulation and each other's compilations run on (a first smoke run
    slower, a repeat no faster). On MuJoCo Warp (``mjx_impl="warp"``) they were off until the forty-ninth
    session: Warp's binding numbers each traced call in the order of tracing and the number is in the program,
    so threads tracing in another order made other programs than the cache held (on one H200 two repeats took
    48.9 / 49.6 s against 38.2 / 41.1 s without). Since a Warp run traces its programs first, in one order
    (:meth:`Experiment.trace_warp_programs`), they help there too: on one H100, paper shapes on Warp, five
    alternated repeats took 24.2-27.3 s with them against 27.7-30.6 s without, each pair 2.5-3.8 s apart
    (waited for 9.2-10.1 s of compilation instead of 11.8-13.0 s), and a first run 94.6 s against 107.5 s
    (one look; docs/performance.md, "Second looks on one H100")."""
    wanted = os.environ.get("MJX_HEXAPOD_PREFETCH", "")
    if wanted not in ("", "0", "1"):
        raise ValueError(f"MJX_HEXAPOD_PREFETCH={wanted!r}: allowed 1 (on), 0 (off) or unset (on a GPU only)")
    return wanted == "1" or (wanted == "" and jax.default_backend() == "gpu")


def chunk_length(block: int) -> int:
    """Generations per compiled chunk: the largest divisor of ``block`` up to 10 (progress every chunk)."""
    return max(d for d in range(1, min(block, 10) + 1) if block % d == 0)


# ------------------------------------------------------------------ the driver


class _Progress:
    """One bar for the whole run (both tasks), updated after every chunk."""

    def __init__(self, total: int, enabled: bool, config: Config):
        self.bar = None
        self.config = config
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="gen", dynamic_ncols=True, file=sys.stderr,
                            desc="source (flat)")

    def update(self, task: str, terrain: str, done_total: int, best_max: float, best_mean: float,
               fail_frac: float, evals_per_s: float) -> None:
        if self.bar is None:
            return
        self.bar.set_description(f"{task} ({terrain})")
        self.bar.set_postfix_str(f"best max over runs {best_max:.3f}, mean over runs {best_mean:.3f}, "
                                 f"failed {100 * fail_frac:.0f}%, {evals_per_s:.0f} evals/s", refresh=False)
        self.bar.update(done_total - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class Experiment:
    """A run folder and the state of its tasks; :meth:`create` or :meth:`resume` it, then :meth:`execute`."""

    def __init__(self, store: RunStore, backend: str, progress: bool = True, log=print):
        self.store = store
        self.config = store.config
        self.backend = resolve_backend(backend)
        self.tasks = tuple(store.meta.get("tasks", TASKS))
        # several processes (parallel.initialize): all evolve the runs together, split over their devices;
        # process 0 alone draws the progress bar and writes the report
        self.primary = parallel.is_primary()
        self.progress = progress and self.primary
        self.log = log
        e = self.config.experiment
        self.generations = {"source": e.generations, "target": e.target_generations}
        self.states: dict = {t: None for t in TASKS}
        self.history: dict = {t: None for t in TASKS}
        self.features = None
        # a run that takes over another's scratch runs (scratch_from) evolves only its transfer runs; the
        # donor's final scratch state and history, [seeds] runs each, join them for the analysis
        self.shared_scratch = bool(store.meta.get("scratch_from"))
        self.scratch: dict | None = None
        self._tasks: dict = {}
        self._chunks: dict = {}
        self._packed: dict = {}
        self._made = threading.RLock()  # the three above are made once, also from the prefetch thread
        self._interrupt = False
        self._seconds_per_gen = None
        self.timings: dict = {}
        self.chunk_log: list = []
        enable_compilation_cache()

    # ----------------------------------------------------------- folder
    @classmethod
    def create(cls, out, config: Config, backend: str = "auto", tasks=TASKS, source_from=None,
               scratch_from=None, **kw) -> "Experiment":
        """A new run folder ``out``. ``source_from``: a run folder whose finished source task this run takes
        over instead of evolving its own (see :meth:`adopt_source`). ``scratch_from``: a finished run whose
        config differs from ``config`` only in ``config.TRANSFER_ONLY``; this run takes over its source task
        and its target task's scratch runs, and evolves only its own transfer runs (half the target task)."""
        if set(tasks) - set(TASKS) or "source" not in tasks:
            raise ValueError(f"tasks={tasks!r}: allowed ('source',) or ('source', 'target')")
        if scratch_from is not None:
            if "target" not in tasks:
                raise ValueError("scratch_from: the run must have the target task")
            if source_from is not None and Path(source_from).resolve() != Path(scratch_from).resolve():
                raise ValueError(f"scratch_from={scratch_from} and source_from={source_from}: the scratch runs' "
                                 "donor gives the source task too (it is the same one), so name one folder")
            source_from = scratch_from
        backend = resolve_backend(backend)
        # control.mjx_impl "auto" resolved before anything compares or stores the config: config.json says
        # which implementation ran, and a resumed run keeps it
        requested, config = config, resolve_mjx_impl(config)
        check_processes(config, backend, tasks, scratch_from is not None)
        prefetch_wanted()  # a bad MJX_HEXAPOD_PREFETCH is refused before the folder is made
        # read the donor before the folder is made: a refusal leaves nothing behind; one checkpoint of a
        # scratch donor gives both its source task and its scratch runs
        scratch = None
        if scratch_from is not None:
            *donated, scratch = _donor_scratch(scratch_from, config, backend)
        else:
            donated = None if source_from is None else _donor_source(source_from, config, backend)
        store = RunStore.create(out, config, backend, tasks, str(jax.devices()[0]))
        if scratch is not None:
            store.update_meta(scratch_from={"folder": str(Path(scratch_from).resolve()), "checkpoint": int(donated[0])})
        exp = cls(store, backend, **kw)
        note = mjx_impl_note(requested, config)
        if note:
            exp.log(note)
        if scratch is not None:
            exp.scratch = scratch
            exp.timings["scratch_from"] = str(scratch_from)
            exp.log(f"scratch runs of the target task taken over from {scratch_from} (checkpoint {donated[0]})")
        if donated is not None:
            exp._adopt(source_from, *donated)
        return exp

    def adopt_source(self, folder) -> None:
        """Take over the finished source task of run ``folder`` (its final states, history and metrics rows),
        read only, instead of evolving it again. The source task reads no field of ``config.TARGET_ONLY``,
        so a run differing from ``folder`` only there evolves the same source gaits from the same keys (bit
        for bit on the native backend; tested). Saved as this run's first checkpoint."""
        self._adopt(folder, *_donor_source(folder, self.config, self.backend))

    def _adopt(self, folder, step: int, tree: dict, rows: list) -> None:
        self.states["source"] = jax.tree.map(jnp.asarray, tree["source"]["state"])
        self.history["source"] = {k: np.array(v) for k, v in tree["source"]["history"].items()}
        for row in rows:
            self.store.append_metrics(row)
        self.store.update_meta(source_from={"folder": str(Path(folder).resolve()), "checkpoint": int(step)})
        self.timings["source_from"] = str(folder)
        self.log(f"source task taken over from {folder} (checkpoint {step})")
        self.save()

    @classmethod
    def resume(cls, out, backend: str | None = None, allow_version_change: bool = False, **kw) -> "Experiment":
        store = RunStore.open(out)
        stored = store.meta.get("backend")
        if backend not in (None, "auto") and resolve_backend(backend) != stored:
            raise RunFolderError(f"--resume {out}: the run used backend {stored!r}, not {backend!r}; "
                                 "a resumed run must use the same backend to stay identical")
        diff = store.version_differences()
        if diff and not allow_version_change:
            named = ", ".join(f"{k}: run {a} vs installed {b}" for k, (a, b) in diff.items())
            raise RunFolderError(f"--resume {out}: package versions differ ({named}); pass "
                                 "--allow-version-change to continue anyway (results may not be identical)")
        check_processes(store.config, stored, tuple(store.meta.get("tasks", TASKS)),
                        bool(store.meta.get("scratch_from")))
        exp = cls(store, stored, **kw)
        exp.restore()
        return exp

    @property
    def out(self) -> Path:
        return self.store.path

    # -------------------------------------------------------------- tasks
    def task(self, name: str, terrain_seed: int | None = None, backend: str | None = None,
             config: Config | None = None) -> HexapodTask:
        """The :class:`HexapodTask` of ``name`` ("source" flat, "target" rough), built once."""
        terrain = "flat" if name == "source" else "rough"
        seed = self.config.experiment.terrain_seed if terrain_seed is None else terrain_seed
        key = (terrain, seed if terrain == "rough" else 0, backend or self.backend, config or self.config)
        with self._made:
            if key not in self._tasks:
                self._tasks[key] = HexapodTask(terrain, key[1], key[3], key[2])
            return self._tasks[key]

    def packed(self, name: str):
        """The task's one compiled evaluation program of shape ``[runs, population]`` (see
        :class:`~mjx_hexapod.evaluation.PackedEvaluator`): initial populations and the report share it."""
        with self._made:
            if name not in self._packed:
                from mjx_hexapod.evaluation import PackedEvaluator

                self._packed[name] = PackedEvaluator(n_runs(name, self.config), self.config.mgg.population,
                                                     self.config)
            return self._packed[name]

    def _chunk_fn(self, n: int, mesh=None):
        """The compiled chunk of ``n`` generations for runs sharded over ``mesh`` (None: one device). On
        MuJoCo Warp the chunk is a ``shard_map`` over the mesh: Warp's step is a custom call that XLA's
        partitioner cannot split, so under a plain sharded ``jit`` every device would gather all runs and
        simulate them all (:func:`parallel.shard_runs_map`); the JAX implementation's ``jit`` splits."""
        mesh = mesh if self.config.control.mjx_impl == "warp" else None
        key = n if mesh is None else (n, mesh)
        with self._made:
            if key not in self._chunks:
                config = self.config

                def chunk(state, task, params):
                    return evolution.run_block(state, task.evaluate, params, n, config)

                if mesh is not None:
                    chunk = parallel.shard_runs_map(chunk, mesh, out_runs_axes=(0, 1))
                # kept on disk for the next process (programs.py): the config and n are what it closes over
                self._chunks[key] = StoredProgram(chunk, "chunk", static=(config, n), donate_argnums=(0,),
                                                  when=lambda state, task, params: task.backend == "mjx")
            return self._chunks[key]

    def prefetch(self) -> list:
        """Start making the MJX programs this run will call ready (``StoredProgram.prefetch``), a thread
        each, while the run goes on: each remaining task's evaluation program (if its generation 0 is still
        to come) and its chunk of generations. In a first run each thread traces, stores and compiles its
        program (on one H100 13-27 s of XLA compilation each for the paper's shapes), in a repeated or
        resumed one it reads it back (1.9-3.7 s each, docs/performance.md); either would otherwise stand in
        the run's way at the program's first call, one after the other. The numbers do not change: the call
        runs the program it would have compiled. Off for native and sharded runs and several processes, and
        unless :func:`prefetch_wanted` (on a GPU unless ``MJX_HEXAPOD_PREFETCH=0``, elsewhere only where
        ``MJX_HEXAPOD_PREFETCH=1`` asks; why is said there). Returns the threads (to join), none where it is
        off."""
        if (not prefetch_wanted() or self.backend != "mjx"
                or jax.process_count() > 1):
            return []
        names = [t for t in self.tasks if parallel.runs_mesh(self._runs(t)) is None and (
            self.states[t] is None or int(parallel.to_host(self.states[t].generation).max()) < self.generations[t])]
        self.prefetched = []

        def work(name, what, call):
            try:
                if call():
                    self.prefetched.append(f"{name} {what}")
            except Exception as err:  # the run's own call compiles what this did not
                self.log(f"note: prefetch of the {name} task's {what} program failed ({err!r:.200}); "
                         "the run compiles it when it needs it")

        threads = [threading.Thread(target=work, args=(name, what, call), name=f"mjx_hexapod prefetch {name} {what}",
                                    daemon=True)
                   for name in names for what, call in self._prefetch_calls(name)]
        for thread in threads:
            thread.start()
        return threads

    def trace_warp_programs(self) -> list:
        """On MuJoCo Warp, trace (and lower, not compile) every task's evaluation and chunk program, in the
        order of ``self.tasks`` and the same in every process, before the run traces anything else; returns
        what it traced (``timings["warp_traced"]``).

        MJX's Warp binding (warp-lang 1.20.1, ``FfiCallable``) numbers each traced call of a Warp function from
        a counter and names each Warp function's target from another, and both go into the program, hence
        into its key in the compilation cache: a program is found in the cache only if the process traced
        the same Warp calls before it. A repeated run that traces its programs in the first run's order finds
        them; programs traced by the prefetch threads in the order they happen to run did not (measured on one
        H200 and on this CPU: docs/performance.md, "Warp's repeat with the prefetch threads"). Traced here in
        one order from the start, the numbers are the same in every process whatever traces the programs'
        later calls (the threads compile what is traced here; a call finds its program traced). A finished
        task's programs are traced too, so that a resumed run's come in the same order (on this CPU a run
        resumed at its target task read the target's chunk from the cache). Off for the JAX implementation
        (its programs carry no such numbers), native and sharded runs and several processes."""
        if (self.config.control.mjx_impl != "warp" or self.backend != "mjx" or jax.process_count() > 1):
            return []
        traced = []
        for name in self.tasks:
            if parallel.runs_mesh(self._runs(name)) is not None:
                continue
            for what, call in self._prefetch_calls(name, "trace", every=True):
                try:
                    if call():
                        traced.append(f"{name} {what}")
                except Exception as err:  # the run's own call traces what this did not
                    self.log(f"note: tracing the {name} task's {what} program first failed ({err!r:.200})")
        return traced

    def _prefetch_calls(self, name: str, method: str = "prefetch", every: bool = False) -> list:
        """``(what, call)`` pairs: the prefetches (``method="trace"``: the traces, :meth:`StoredProgram.trace`)
        of task ``name``'s programs, arguments placed as the run's calls place theirs (fresh populations and
        keys uncommitted, the state committed to one device); the evaluation program only while the task's
        initial evaluation is still to come, unless ``every``."""
        from mjx_hexapod.evaluation import _tables

        cfg = self.config
        calls = []
        if every or self.states[name] is None:  # the initial evaluation is still to come
            rows = n_runs(name, cfg)

            def evaluation():
                task = self.task(name)
                keys = jax.eval_shape(lambda: jax.random.split(jax.random.key(0), rows))
                return getattr(self.packed(name).evaluate_runs, method)(
                    task, _tables(task, rows), population_template(cfg, rows), keys,
                    jax.ShapeDtypeStruct((), jnp.float32))
            calls.append(("evaluation", evaluation))

        def chunk():
            one = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
            state = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type,
                                                                sharding=one),
                                 state_template(name, cfg, self._runs(name)))
            params = evolution.make_strategy(cfg).default_params
            return getattr(self._chunk_fn(chunk_length(cfg.experiment.block)), method)(state, self.task(name), params)
        calls.append(("chunk", chunk))
        return calls

    # -------------------------------------------------------- checkpoints
    def _step(self) -> int:
        """Monotonic checkpoint step: generations done over both tasks."""
        done = 0
        for t in TASKS:
            if self.states[t] is not None:
                done += int(parallel.to_host(self.states[t].generation).max()) + (1 if t == "target" else 0)
        return done

    def _runs(self, name: str) -> int:
        """Runs the task evolves: without the scratch half of the target task where it is taken over."""
        return self.config.experiment.seeds if name == "target" and self.shared_scratch else \
            n_runs(name, self.config)

    def _tree(self) -> dict:
        tree = {"stage": np.asarray(0 if self.states["target"] is None else 1, np.int32)}
        for t in TASKS:
            if self.states[t] is not None:
                state = _runs_slice(self.states[t], 0, self._runs(t))  # without a joined scratch half
                tree[t] = {"state": parallel.to_host(state),
                           "history": {k: np.asarray(v) for k, v in self.history[t].items()}}
        if self.features is not None:
            tree["features"] = np.asarray(self.features)
        if self.scratch is not None:
            tree["scratch"] = {"state": jax.tree.map(np.asarray, self.scratch["state"]),
                               "history": {k: np.asarray(v) for k, v in self.scratch["history"].items()}}
        return tree

    def _template(self, stage: int) -> dict:
        tree = {"stage": jax.ShapeDtypeStruct((), jnp.int32)}
        for t in TASKS[: stage + 1]:
            tree[t] = {"state": state_template(t, self.config, self._runs(t)),
                       "history": history_template(t, self.config, self.generations[t])}
        if self.shared_scratch:
            s = self.config.experiment.seeds
            tree["scratch"] = {"state": state_template("target", self.config, s),
                               "history": history_template("target", self.config, self.generations["target"], s)}
        if stage >= 1:
            e = self.config.experiment
            tree["features"] = jax.ShapeDtypeStruct((e.seeds, e.source_trials, feat.n_features(self.config)),
                                                    jnp.float32)
        return tree

    def save(self) -> None:
        """Checkpoint the run. With several processes every process gathers the state (a collective) and
        process 0 alone writes it: orbax writes numpy leaves from process 0 only, and a resumed run hands
        process 0's checkpoint to the others (:meth:`restore`)."""
        step, tree = self._step(), self._tree()
        if self.primary:
            self.store.save(step, tree)

    def checkpointed_features(self):
        """The transfer features in the run's newest checkpoint that holds them (read only), or None."""
        if not (self.out / "checkpoints").exists():
            return None
        found = self.store.restore_latest([self._template(1)], log=lambda line: None, set_aside=False)
        return None if found is None else np.asarray(found[1]["features"])

    def load_final(self) -> None:
        """The finished run's final states from its newest checkpoint, read only (a post-hoc look such as
        ``benchmarks/fidelity.py --validate``): the target task with all its runs (a taken-over scratch half
        joined). :class:`RunFolderError` if no checkpoint holds the finished target task."""
        found = self.store.restore_latest([self._template(1)], log=lambda line: None, set_aside=False)
        done = None if found is None else int(np.asarray(found[1]["target"]["state"].generation).max())
        if done != self.generations["target"]:
            raise RunFolderError(f"{self.out}: no checkpoint holds the finished target task "
                                 f"({'none is readable' if found is None else f'generation {done}'})")
        self._load(found[1])
        self._join_scratch()

    def _load(self, tree: dict) -> None:
        """States, histories, features and a taken-over scratch half from a checkpoint tree."""
        for t in TASKS:
            if t in tree:
                self.states[t] = jax.tree.map(jnp.asarray, tree[t]["state"])
                self.history[t] = {k: np.array(v) for k, v in tree[t]["history"].items()}
        self.features = np.asarray(tree["features"]) if "features" in tree else None
        if "scratch" in tree:
            self.scratch = {"state": jax.tree.map(jnp.asarray, tree["scratch"]["state"]),
                            "history": {k: np.array(v) for k, v in tree["scratch"]["history"].items()}}

    def _join_scratch(self) -> None:
        """All target runs again for the analysis where the scratch half was taken over: transfer, then scratch."""
        if self.shared_scratch:
            self.states["target"] = _runs_concat(self.states["target"], self.scratch["state"])

    def restore(self) -> None:
        """Load the newest complete checkpoint; fall back to older ones if it is unreadable. With several
        processes, process 0 reads its checkpoint and every process goes on from that one."""
        templates = [self._template(1), self._template(0)]
        found = self.store.restore_latest(templates, log=self.log) if self.primary else None
        found = _checkpoint_from_primary(found, templates)
        if found is None:
            self.log(f"no complete checkpoint in {self.out}: starting the run from the beginning")
            self.store.drop_metrics()
            return
        step, tree = found
        self._load(tree)

        def keep(row):
            st = self.states.get(row.get("task"))
            return st is not None and row["generation"] <= int(np.asarray(st.generation).max())

        self.store.keep_metrics(keep)
        done = ", ".join(f"{t} generation {int(np.asarray(self.states[t].generation).max())}"
                         for t in TASKS if self.states[t] is not None)
        whose = "" if self.primary else "process 0's "
        self.log(f"resumed {self.out} from {whose}checkpoint {step} ({done})")

    # ---------------------------------------------------------- execution
    def _init_task(self, name: str) -> None:
        t0 = time.time()
        k_run, pop, fit = self.initial_evaluation(name)
        state = evolution.init_from_fitness(k_run, pop, fit, self.config)
        state = jax.tree.map(jnp.asarray, parallel.from_primary(state))  # one start for every process
        hist = {}
        for k, spec in history_template(name, self.config, self.generations[name]).items():
            hist[k] = np.zeros(spec.shape, spec.dtype)
        s0 = evolution.stats(state, state.failures, self.config.mgg.population * self.config.fitness.samples,
                             self.config)
        for k in hist:
            hist[k][0] = np.asarray(getattr(s0, k))
        if name == "target" and self.shared_scratch:
            # generation 0 was evaluated for all runs (one program with the report's re-evaluations); the
            # scratch half goes on as the donor's runs, whose history fills the scratch columns
            s = self.config.experiment.seeds
            state = _runs_slice(state, 0, s)
            for k in hist:
                hist[k][:, s:] = self.scratch["history"][k]
        self.states[name], self.history[name] = state, hist
        self.timings[f"{name}_init_s"] = round(time.time() - t0, 3)
        self._write_row(name, 0)

    def initial_evaluation(self, name: str, features=None):
        """``(run keys, populations [R, P], Fitness [R, P])`` of the task's generation 0: the populations
        built from the run's keys (target: from ``features``, default the run's) and evaluated with its
        program. Called again after the run, it rebuilds what generation 0 saw (the jumpstart's second look)."""
        if name == "source":
            keys, pop = source_populations(self.config)
        else:
            keys, pop = target_populations(self.features if features is None else features, self.config)
        k_run, pop, k_eval = evolution.initial_keys(keys, self.config, pop)
        fit = self.packed(name).rows(self.task(name), pop, k_eval,
                                     jnp.float32(self.config.fitness.samples > 1))
        return k_run, pop, fit

    def _write_row(self, name: str, gen: int) -> None:
        h = self.history[name]
        fails = h["failures"][gen].sum(0)
        row = {"task": name, "generation": gen, "evaluations": int(h["evaluations"][gen].max()),
               "best": [round(float(x), 6) for x in h["best"][gen]],
               "mean": [round(float(x), 6) for x in h["mean"][gen]],
               "failed": {c: int(v) for c, v in zip(CAUSES, fails)},
               "samples": int(h["samples"][gen].sum()), "time": round(time.time(), 3)}
        if name == "target":
            s = self.config.experiment.seeds
            row["transfer_best"], row["scratch_best"] = row["best"][:s], row["best"][s:]
        self.store.append_metrics(row)

    def _run_task(self, name: str, bar: _Progress, offset: int) -> None:
        e = self.config.experiment
        gens = self.generations[name]
        if self.states[name] is None:
            self._init_task(name)
        task = self.task(name)
        params = evolution.make_strategy(self.config).default_params
        runs = self._runs(name)
        mesh = parallel.runs_mesh(runs) if self.backend == "mjx" else None
        if mesh is None:
            # Committed inputs from the first call on: a first call with uncommitted arrays and later calls
            # with the (committed) outputs of the previous chunk would compile the chunk twice.
            self.states[name] = jax.device_put(self.states[name], jax.local_devices()[0])
        else:  # the runs axis over every local device
            self.states[name] = parallel.shard_runs(self.states[name], mesh)
            task, params = parallel.replicate(task, mesh), parallel.replicate(params, mesh)
        self.timings[f"{name}_devices"] = 1 if mesh is None else int(mesh.devices.size)
        done = int(parallel.to_host(self.states[name].generation).max())
        next_ckpt = (done // e.checkpoint_every + 1) * e.checkpoint_every
        chunk = chunk_length(e.block)
        t_task = time.time()
        evals0 = int(self.history[name]["evaluations"][done].sum())
        stop = False
        while done < gens:
            block_end = min((done // e.block + 1) * e.block, gens)
            while done < block_end:
                n = min(chunk, block_end - done)
                t0 = time.time()
                state, st = self._chunk_fn(n, mesh)(self.states[name], task, params)
                st = parallel.to_host(st)
                self.states[name] = state
                for k in self.history[name]:
                    self.history[name][k][done + 1:done + 1 + n, :runs] = getattr(st, k)
                done += n
                self._seconds_per_gen = (time.time() - t0) / n
                self.chunk_log.append({"task": name, "generation": done, "generations": n,
                                       "seconds": round(time.time() - t0, 4)})
                h = self.history[name]
                fails = h["failures"][done].sum() / max(int(h["samples"][done].sum()), 1)
                evals = int(h["evaluations"][done].sum()) - evals0
                bar.update(name, task.terrain, offset + done, float(h["best"][done].max()),
                           float(h["best"][done].mean()), fails, evals / max(time.time() - t_task, 1e-9))
                # all processes stop at one chunk: they decide on the flag they share here; the handler may
                # set this process's own flag again before the lines below, which must not act on it alone
                stop = parallel.any_process(self._interrupt)
                if stop:
                    break
            self._write_row(name, done)
            if done >= next_ckpt or done == gens or stop:
                self.save()
                next_ckpt = (done // e.checkpoint_every + 1) * e.checkpoint_every
            if stop:
                raise self._interrupted(f"interrupted at {name} generation {done}; checkpoint saved.")
        if parallel.spans_processes(mesh):  # every process holds the whole state from here on
            self.states[name] = jax.tree.map(jnp.asarray, parallel.to_host(self.states[name]))
        self.timings[f"{name}_s"] = round(time.time() - t_task, 3)

    def best_of(self, name: str) -> Chromosome:
        """Best individual of every run of ``name``, ``Chromosome[R]``."""
        return evolution.best_individuals(self.states[name])

    def _interrupted(self, stopped: str, after: str = "") -> Interrupted:
        """The :class:`Interrupted` to raise once the checkpoints are written, saying how to resume."""
        self.store.wait()
        multi = "" if jax.process_count() == 1 else (" and the same --coordinator-address, --num-processes and "
                                                     "--process-id as this process, on every process")
        return Interrupted(stopped, f"Resume with: python experiments/transfer.py --resume "
                                    f"{parallel.named_folder(self.out)}{multi}{after}")

    def request_stop(self) -> None:
        """Ask the run to stop as a first Ctrl-C does: after the current chunk, with a checkpoint saved, where
        :meth:`execute` raises :class:`Interrupted`. Callable from any thread (a timer, a notebook's button)."""
        self._interrupt = True

    def _on_sigint(self, signum, frame) -> None:
        if self._interrupt:  # a second Ctrl-C: stop at once (the last checkpoint stays)
            raise KeyboardInterrupt
        self._interrupt = True
        chunk = chunk_length(self.config.experiment.block)
        eta = f"about {math.ceil(self._seconds_per_gen * chunk)} s" if self._seconds_per_gen else "a moment"
        print(f"\nSIGINT: finishing the current chunk of {chunk} generations ({eta}), then saving a "
              "checkpoint; press Ctrl-C again to stop at once", file=sys.stderr, flush=True)

    def execute(self, handle_sigint: bool = True) -> dict:
        """Run (or continue) every stage; returns the results dict (also written as results.json). With
        several processes, process 0 returns it; the others return None once process 0 has written it."""
        from mjx_hexapod import analysis, evaluation, writers

        old = signal.signal(signal.SIGINT, self._on_sigint) if handle_sigint and \
            threading.current_thread() is threading.main_thread() else None
        total = sum(self.generations[t] for t in self.tasks)
        bar = _Progress(total, self.progress, self.config)
        t_all = time.time()
        preloaded_before = set(rollout.WARP_PRELOADED)
        t_traced = time.time()
        warp_traced = self.trace_warp_programs()  # before the prefetch threads and the run trace anything
        if warp_traced:
            self.timings["warp_traced"] = warp_traced
            self.timings["warp_trace_s"] = round(time.time() - t_traced, 3)
        prefetching = self.prefetch()
        try:
            bar.update("source", "flat", int(np.asarray(self.states["source"].generation).max())
                       if self.states["source"] is not None else 0, float("nan"), float("nan"), 0.0, 0.0)
            self._run_task("source", bar, 0)
            if "target" in self.tasks:
                if self.features is None:
                    t0 = time.time()
                    self.features = parallel.from_primary(
                        np.asarray(knowledge_features(self.best_of("source"), self.config)))
                    self.timings["transfer_s"] = round(time.time() - t0, 3)
                self._run_task("target", bar, self.generations["source"])
                self._join_scratch()
        finally:
            bar.close()
            if old is not None:
                signal.signal(signal.SIGINT, old)
            for thread in prefetching:  # done long before, unless the run stopped early: none outlives it
                thread.join()
            if prefetching:
                self.timings["prefetched"] = sorted(self.prefetched)
            # MuJoCo Warp's step modules compiled at once (rollout.preload_warp) by this run, not an earlier one
            preloads = [v for d, v in rollout.WARP_PRELOADED.items() if d not in preloaded_before]
            if preloads:
                self.timings["warp_preload_s"] = max(preloads)
        if not self.primary:  # the checkpoints and the report are process 0's
            self.store.close()
            parallel.wait_for_all("mjx_hexapod report")
            return None
        try:
            t0 = time.time()
            # each finished part kept in evaluation/ until results.json is written: a resume redoes the rest only
            evals = evaluation.evaluate_run(self, keep=self.store.path / "evaluation")
            self.timings["evaluation_s"] = round(time.time() - t0, 3)
            t0 = time.time()
            results = analysis.results(self.history, self.config, self.tasks, evals, self.backend)
            results["timings"] = self.timings
            results["chunks"] = self.chunk_log
            writers.write_all(self, results, evals)
            self.timings["report_s"] = round(time.time() - t0, 3)
            self.timings["total_s"] = round(time.time() - t_all, 3)
        except KeyboardInterrupt:
            # every generation is in the last checkpoint; without results.json a resume redoes only this part
            raise self._interrupted("interrupted during the final evaluation and report (every generation is "
                                    "saved, and the evaluation's finished parts; no results.json written).",
                                    " (it redoes the unfinished parts of the evaluation and the report only)") from None
        self.store.write_json("results.json", results)
        shutil.rmtree(self.store.path / "evaluation", ignore_errors=True)  # in results.json now
        self.store.close()
        parallel.wait_for_all("mjx_hexapod report")
        return results


def _open_donor(folder, config: Config, backend: str, arg: str, what: str, differences, free: str) -> "Experiment":
    """Run ``folder`` opened read only for :func:`_donor_source` / :func:`_donor_scratch`:
    :class:`RunFolderError` naming what differs where ``differences(config, its config)`` is not empty
    (fields outside ``config.<free>``), or the backend or the package versions differ."""
    donor = RunStore.open(folder)
    diff = differences(config, donor.config)
    if diff:
        named = ", ".join(f"{k}: {a!r} here vs {b!r} there" for k, (a, b) in sorted(diff.items()))
        raise RunFolderError(f"{arg}={folder}: its {what} not this run's ({named}); only the fields of "
                             f"config.{free} may differ")
    if donor.meta.get("backend") != backend:
        raise RunFolderError(f"{arg}={folder}: it ran on backend {donor.meta.get('backend')!r}, "
                             f"this run uses {backend!r}")
    changed = donor.version_differences()
    if changed:
        named = ", ".join(f"{k}: {a} there vs installed {b}" for k, (a, b) in changed.items())
        raise RunFolderError(f"{arg}={folder}: package versions differ ({named})")
    return Experiment(donor, backend, progress=False)


def _donor_checkpoint(reader: "Experiment", arg: str, folder, task: str, templates, generations: int):
    """``(step, tree)`` of the donor's newest checkpoint, which must hold ``task`` finished, read only. With
    several processes, process 0's checkpoint (the others keep none) in every process."""
    found = reader.store.restore_latest(templates, log=lambda line: None, set_aside=False) \
        if parallel.is_primary() else None
    found = _checkpoint_from_primary(found, templates)
    done = None if found is None else int(np.asarray(found[1][task]["state"].generation).max())
    if done != generations:
        raise RunFolderError(f"{arg}={folder}: no checkpoint there holds the finished {task} task "
                             f"({'none is readable' if found is None else f'generation {done} of {generations}'})")
    return found


def _donor_source(folder, config: Config, backend: str):
    """``(step, checkpoint tree, source metrics rows)`` of run ``folder``'s finished source task, read only;
    :class:`RunFolderError` naming what differs if its source task is not ``config``'s."""
    from mjx_hexapod.config import source_differences

    reader = _open_donor(folder, config, backend, "source_from", "source task is", source_differences, "TARGET_ONLY")
    step, tree = _donor_checkpoint(reader, "source_from", folder, "source",
                                   [reader._template(1), reader._template(0)], config.experiment.generations)
    rows = [r for r in reader.store.read_metrics() if r.get("task") == "source"]
    return step, tree, rows


def _donor_scratch(folder, config: Config, backend: str):
    """``(step, checkpoint tree, source metrics rows, {"state", "history"})``: what :func:`_donor_source`
    gives, and the final state and the history of the scratch runs of run ``folder``'s finished target task
    (``[seeds]`` runs each), from one checkpoint, read only; :class:`RunFolderError` naming what differs if
    that run's config differs from ``config`` outside ``config.TRANSFER_ONLY``."""
    from mjx_hexapod.config import scratch_differences

    reader = _open_donor(folder, config, backend, "scratch_from", "scratch runs are", scratch_differences,
                         "TRANSFER_ONLY")
    step, tree = _donor_checkpoint(reader, "scratch_from", folder, "target", [reader._template(1)],
                                   config.experiment.target_generations)
    s = config.experiment.seeds
    if "scratch" in tree:  # the donor took its scratch runs over in turn
        state, hist = tree["scratch"]["state"], tree["scratch"]["history"]
    else:
        state = _runs_slice(tree["target"]["state"], s)
        hist = {k: v[:, s:] for k, v in tree["target"]["history"].items()}
    rows = [r for r in reader.store.read_metrics() if r.get("task") == "source"]
    return step, tree, rows, {"state": jax.tree.map(jnp.asarray, state),
                              "history": {k: np.array(v) for k, v in hist.items()}}


def default_out(root: str = "runs") -> Path:
    return Path(root) / time.strftime("%Y%m%d-%H%M%S")


__all__ = ["Experiment", "Interrupted", "RunFolderError", "default_out", "source_keys", "target_keys",
           "target_populations", "knowledge_features", "state_template", "history_template"]
