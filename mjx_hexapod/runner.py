"""Experiment runner: source task, transfer, target task, in compiled blocks with checkpoints.

One run folder holds everything:

* ``config.json``: the full config, package versions, device, backend, git commit;
* ``metrics.jsonl``: a row per block (task, generation, evaluations, per-run best/mean);
* ``checkpoints/``: orbax ``CheckpointManager`` (every ``checkpoint_every``
  generations at block ends, the last ``keep_checkpoints`` kept);
* ``results.json`` and, from :mod:`mjx_hexapod.report`, figures, ``phases.md`` and videos.

Each task advances all its runs together: one jitted ``lax.scan`` of
``experiment.block`` generations (:func:`mgg.run_block`) per call; the
Python loop between blocks only logs, draws the progress bar and saves.
Keys are derived from the seed index and folded with the generation, so a
run resumed from a checkpoint continues bit-identically.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import signal
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import features as feat
from mjx_hexapod import mgg
from mjx_hexapod.config import Config, ConfigError, from_dict
from mjx_hexapod.evaluate import make_evaluator, resolve_backend
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.transfer import initial_population

PACKAGES = ("mjx_hexapod", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "orbax-checkpoint")
TASKS = ("source", "target")
# Fields that may differ between a run folder and a resumed process.
VOLATILE_META = ("device", "git_commit", "python", "started")


class RunFolderError(RuntimeError):
    """The run folder cannot be used as asked (exists, or belongs to another config)."""


class Interrupted(RuntimeError):
    """SIGINT arrived; the block finished, a checkpoint was saved."""


def versions() -> dict:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        return subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _key_data(states: mgg.MGGState) -> mgg.MGGState:
    return dataclasses.replace(states, key=jax.random.key_data(states.key))


def _wrap_key(states: mgg.MGGState) -> mgg.MGGState:
    return dataclasses.replace(states, key=jax.random.wrap_key_data(jnp.asarray(states.key)))


def source_keys(config: Config) -> jax.Array:
    """``[seeds * source_trials]`` keys: seed ``s``, trial ``t`` at index ``s * trials + t``."""
    e = config.experiment
    return jnp.stack([jax.random.fold_in(jax.random.fold_in(jax.random.key(s), 1), t)
                      for s in range(e.seeds) for t in range(e.source_trials)])


def target_keys(config: Config) -> jax.Array:
    """``[seeds]`` keys, shared by the transfer and scratch runs of a seed (paired design)."""
    return jnp.stack([jax.random.fold_in(jax.random.key(s), 2) for s in range(config.experiment.seeds)])


@dataclasses.dataclass
class TaskSpec:
    name: str
    terrain: str
    terrain_seed: int
    generations: int


def task_specs(config: Config) -> dict[str, TaskSpec]:
    e = config.experiment
    return {"source": TaskSpec("source", "flat", 0, e.generations),
            "target": TaskSpec("target", "rough", e.terrain_seed, e.target_generations)}


class Run:
    """A run folder and the state of its tasks; ``Run.create`` or ``Run.resume`` it, then ``execute``."""

    def __init__(self, out: Path, config: Config, backend: str, progress: bool = True, log=print,
                 tasks=TASKS):
        unknown = set(tasks) - set(TASKS)
        if unknown or "source" not in tasks:
            raise ValueError(f"tasks={tasks!r}: allowed ('source',) or ('source', 'target')")
        self.tasks = tuple(tasks)
        self.out = Path(out)
        self.config = config
        self.backend = resolve_backend(backend)
        self.progress = progress
        self.log = log
        self.specs = task_specs(config)
        self._evaluators: dict = {}
        self._blocks: dict = {}
        self._interrupt = False
        # Filled as tasks run: states [R], history of GenerationStats [gens+1, R] as numpy.
        self.states: dict[str, mgg.MGGState | None] = {t: None for t in TASKS}
        self.history: dict[str, dict | None] = {t: None for t in TASKS}
        self.features: np.ndarray | None = None
        self._manager = None

    # ----------------------------------------------------------------- folder
    @classmethod
    def create(cls, out, config: Config, backend: str = "auto", **kw) -> "Run":
        out = Path(out)
        check_out_arg(out)
        run = cls(out, config, backend, **kw)
        out.mkdir(parents=True, exist_ok=True)
        meta = run.metadata()
        (out / "config.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        return run

    @classmethod
    def resume(cls, out, backend: str | None = None, allow_version_change: bool = False, **kw) -> "Run":
        out = Path(out)
        meta = read_metadata(out)
        config = from_dict(meta["config"])
        stored_backend = meta.get("backend")
        if backend not in (None, "auto") and resolve_backend(backend) != stored_backend:
            raise RunFolderError(f"--resume {out}: the run used backend {stored_backend!r}, not {backend!r}; "
                                 "a resumed run must use the same backend to stay identical")
        now = versions()
        diff = {k: (meta["versions"].get(k), v) for k, v in now.items() if meta["versions"].get(k) != v}
        if diff and not allow_version_change:
            named = ", ".join(f"{k}: run {a} vs installed {b}" for k, (a, b) in diff.items())
            raise RunFolderError(f"--resume {out}: package versions differ ({named}); pass "
                                 "--allow-version-change to continue anyway (results may not be identical)")
        run = cls(out, config, stored_backend, tasks=tuple(meta.get("tasks", TASKS)), **kw)
        run.restore()
        return run

    def metadata(self) -> dict:
        return {
            "config": self.config.to_dict(),
            "backend": self.backend,
            "tasks": list(self.tasks),
            "versions": versions(),
            "device": str(jax.devices()[0]),
            "python": platform.python_version(),
            "git_commit": _git_commit(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }

    # ------------------------------------------------------------ checkpoints
    @property
    def manager(self):
        if self._manager is None:
            import orbax.checkpoint as ocp

            opts = ocp.CheckpointManagerOptions(max_to_keep=self.config.experiment.keep_checkpoints, create=True)
            self._manager = ocp.CheckpointManager((self.out / "checkpoints").resolve(), options=opts)
        return self._manager

    def _step(self) -> int:
        """Monotonic checkpoint step: generations done over both tasks."""
        done = 0
        for t in TASKS:
            if self.states[t] is not None:
                done += int(np.asarray(self.states[t].generation).max()) + (1 if t == "target" else 0)
        return done

    def _tree(self) -> dict:
        tree = {"stage": np.asarray(0 if self.states["target"] is None else 1, np.int32)}
        for t in TASKS:
            if self.states[t] is not None:
                tree[t] = {"state": jax.tree.map(np.asarray, _key_data(self.states[t])),
                           "history": {k: np.asarray(v) for k, v in self.history[t].items()}}
        if self.features is not None:
            tree["features"] = np.asarray(self.features)
        return tree

    def save(self) -> None:
        import orbax.checkpoint as ocp

        self.manager.save(self._step(), args=ocp.args.StandardSave(self._tree()), force=True)
        self.manager.wait_until_finished()

    def _template(self, stage: int) -> dict:
        tree = {"stage": np.zeros((), np.int32)}
        for t in TASKS[: stage + 1]:
            n_runs = self._n_runs(t)
            gens = self.specs[t].generations
            state = jax.eval_shape(lambda: _key_data(self._fake_state(n_runs)))
            hist = {k: jax.ShapeDtypeStruct((gens + 1, n_runs) + s, d) for k, (s, d) in self._hist_fields().items()}
            tree[t] = {"state": state, "history": hist}
        if stage >= 1:
            e = self.config.experiment
            tree["features"] = jax.ShapeDtypeStruct((e.seeds, e.source_trials, feat.N_FEATURES), jnp.float32)
        return tree

    def _hist_fields(self) -> dict:
        g = self.config.mgg
        return {"best": ((), jnp.float32), "mean": ((), jnp.float32),
                "posture_counts": ((g.max_postures - g.min_postures + 1,), jnp.int32),
                "evaluations": ((), jnp.int32), "failed": ((), jnp.int32)}

    def _fake_state(self, n_runs: int) -> mgg.MGGState:
        g = self.config.mgg
        pop = Chromosome(jnp.zeros((n_runs, g.population, g.padded_postures, 18), jnp.float32),
                         jnp.zeros((n_runs, g.population), jnp.int32))
        return mgg.MGGState(pop, jnp.zeros((n_runs, g.population), jnp.float32),
                            jax.vmap(jax.random.key)(jnp.arange(n_runs)), jnp.zeros(n_runs, jnp.int32),
                            jnp.zeros(n_runs, jnp.int32), jnp.zeros(n_runs, jnp.int32))

    def restore(self) -> None:
        """Load the newest complete checkpoint; fall back to older ones if it is unreadable."""
        import orbax.checkpoint as ocp

        steps = sorted(self.manager.all_steps(), reverse=True)
        bad = []
        for step in steps:
            tree, errors = None, []
            for stage in (1, 0):  # the tree's shape depends on the stage it was saved at
                try:
                    tree = self.manager.restore(step, args=ocp.args.StandardRestore(self._template(stage)))
                    break
                except Exception as err:  # noqa: BLE001 - unreadable: try the other shape, then an older step
                    errors.append(f"{type(err).__name__}: {str(err)[:200]}")
            if tree is None:
                self.log(f"checkpoint {step} is incomplete or corrupt ({errors[-1]}); falling back to an older one")
                bad.append(step)
                continue
            self._set_aside(bad)
            for t in TASKS:
                if t in tree:
                    self.states[t] = _wrap_key(jax.tree.map(jnp.asarray, tree[t]["state"]))
                    self.history[t] = {k: np.asarray(v) for k, v in tree[t]["history"].items()}
            self.features = np.asarray(tree["features"]) if "features" in tree else None
            self._truncate_metrics()
            self.log(f"resumed {self.out} from checkpoint {step} ({self._describe()})")
            return
        self._set_aside(bad)
        self.log(f"no complete checkpoint in {self.out}: starting the run from the beginning")
        (self.out / "metrics.jsonl").unlink(missing_ok=True)

    def _set_aside(self, steps) -> None:
        """Move unreadable checkpoints to corrupt_checkpoints/ (kept for inspection, out of orbax's way)."""
        if not steps:
            return
        import shutil

        self.manager.wait_until_finished()
        self._manager.close()
        self._manager = None
        dest = self.out / "corrupt_checkpoints"
        dest.mkdir(exist_ok=True)
        for step in steps:
            src = self.out / "checkpoints" / str(step)
            if src.exists():
                shutil.move(str(src), str(dest / f"{step}-{int(time.time())}"))

    def _describe(self) -> str:
        return ", ".join(f"{t} generation {int(np.asarray(self.states[t].generation).max())}"
                         for t in TASKS if self.states[t] is not None)

    def _truncate_metrics(self) -> None:
        """Drop metrics rows past the restored generations (so no row appears twice)."""
        path = self.out / "metrics.jsonl"
        if not path.exists():
            return
        keep = []
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a row cut off by a kill
            st = self.states.get(row["task"])
            if st is not None and row["generation"] <= int(np.asarray(st.generation).max()):
                keep.append(line)
        path.write_text("".join(k + "\n" for k in keep))

    # -------------------------------------------------------------- execution
    def _n_runs(self, task: str) -> int:
        e = self.config.experiment
        return e.seeds * e.source_trials if task == "source" else 2 * e.seeds

    def evaluator(self, task: str, terrain_seed: int | None = None):
        spec = self.specs[task]
        seed = spec.terrain_seed if terrain_seed is None else terrain_seed
        key = (spec.terrain, seed)
        if key not in self._evaluators:
            self._evaluators[key] = make_evaluator(spec.terrain, seed, self.backend, self.config)
        return self._evaluators[key]

    def _block_fn(self, task: str, n: int):
        if (task, n) not in self._blocks:
            ev = self.evaluator(task)
            self._blocks[(task, n)] = jax.jit(lambda s: mgg.run_block(s, ev, n, self.config))
        return self._blocks[(task, n)]

    def _init_task(self, task: str) -> None:
        ev = jax.jit(self.evaluator(task))
        if task == "source":
            keys = source_keys(self.config)
            states = mgg.init_runs(keys, ev, self.config)
        else:
            keys = target_keys(self.config)
            e = self.config.experiment
            f = jnp.asarray(self.features)  # [seeds, trials, F]
            k_pop = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
            transfer_pop = jax.vmap(lambda fs, k: initial_population(fs, k, self.config))(f, k_pop)
            scratch_pop = jax.vmap(lambda k: mgg.init_population(k, self.config))(k_pop)
            pop = jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), transfer_pop, scratch_pop)
            both = jnp.concatenate([keys, keys], 0)
            states = mgg.init_runs(both, ev, self.config, population=pop)
            assert states.fitness.shape[0] == 2 * e.seeds
        self.states[task] = states
        gens = self.specs[task].generations
        s0 = jax.vmap(lambda x: mgg.stats(x, self.config))(states)
        hist = {}
        for k, (shape, dtype) in self._hist_fields().items():
            h = np.zeros((gens + 1, self._n_runs(task)) + shape, dtype)
            h[0] = np.asarray(getattr(s0, k))
            hist[k] = h
        self.history[task] = hist
        self._write_row(task, 0)

    def _write_row(self, task: str, gen: int) -> None:
        h = self.history[task]
        row = {"task": task, "generation": gen, "evaluations": int(h["evaluations"][gen].max()),
               "best": [round(float(x), 6) for x in h["best"][gen]],
               "mean": [round(float(x), 6) for x in h["mean"][gen]],
               "failed": int(h["failed"][gen].sum()), "time": round(time.time(), 3)}
        if task == "target":
            s = self.config.experiment.seeds
            row["transfer_best"], row["scratch_best"] = row["best"][:s], row["best"][s:]
        with open(self.out / "metrics.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")

    def _run_task(self, task: str) -> None:
        e = self.config.experiment
        gens = self.specs[task].generations
        if self.states[task] is None:
            self._init_task(task)
        done = int(np.asarray(self.states[task].generation).max())
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=gens, initial=done, desc=f"{task} ({self.specs[task].terrain})", unit="gen",
                       dynamic_ncols=True, file=sys.stderr)
        t0, evals0 = time.time(), int(self.history[task]["evaluations"][done].sum())
        next_ckpt = (done // e.checkpoint_every + 1) * e.checkpoint_every
        try:
            while done < gens:
                n = min(e.block, gens - done)
                states, st = self._block_fn(task, n)(self.states[task])
                st = jax.tree.map(np.asarray, st)
                self.states[task] = states
                for k in self.history[task]:
                    self.history[task][k][done + 1:done + 1 + n] = getattr(st, k)
                done += n
                self._write_row(task, done)
                if bar is not None:
                    evals = int(self.history[task]["evaluations"][done].sum()) - evals0
                    bar.set_postfix(best=f"{self.history[task]['best'][done].max():.3f}",
                                    evals_per_s=f"{evals / max(time.time() - t0, 1e-9):.0f}")
                    bar.update(n)
                if done >= next_ckpt or done == gens or self._interrupt:
                    self.save()
                    next_ckpt = (done // e.checkpoint_every + 1) * e.checkpoint_every
                if self._interrupt:
                    raise Interrupted(f"interrupted at {task} generation {done}; checkpoint saved. "
                                      f"Resume with: python experiments/transfer.py --resume {self.out}")
        finally:
            if bar is not None:
                bar.close()

    def best_of(self, task: str) -> Chromosome:
        """Best individual of every run of ``task``, ``Chromosome[R]``."""
        s = self.states[task]
        i = jnp.argmax(s.fitness, -1)
        return jax.tree.map(lambda x: x[jnp.arange(x.shape[0]), i], s.population)

    def execute(self, handle_sigint: bool = True) -> dict:
        """Run (or continue) both tasks; returns the results dict (also written as results.json)."""
        old = None
        if handle_sigint:
            def on_sigint(signum, frame):
                self._interrupt = True
                self.log("\nSIGINT: finishing the current block, then saving a checkpoint ...")

            old = signal.signal(signal.SIGINT, on_sigint)
        try:
            self._run_task("source")
            e = self.config.experiment
            if "target" in self.tasks and self.features is None:
                best = self.best_of("source")
                self.features = np.asarray(feat.batch_features(best, self.config)).reshape(
                    e.seeds, e.source_trials, feat.N_FEATURES)
            if "target" in self.tasks:
                self._run_task("target")
        finally:
            if handle_sigint:
                signal.signal(signal.SIGINT, old)
        from mjx_hexapod import report

        results = report.results(self) if "target" in self.tasks else report.source_results(self)
        (self.out / "results.json").write_text(json.dumps(results, indent=2))
        if self._manager is not None:
            self._manager.wait_until_finished()
        return results


def read_metadata(out) -> dict:
    """A run folder's config.json (RunFolderError if it is not a run folder)."""
    path = Path(out) / "config.json"
    if not path.exists():
        raise RunFolderError(f"--resume {out}: no config.json there, so it is not a run folder")
    return json.loads(path.read_text())


def stored_config(out) -> Config:
    """The config a run folder was made with."""
    return from_dict(read_metadata(out)["config"])


def default_out(root: str = "runs") -> Path:
    return Path(root) / time.strftime("%Y%m%d-%H%M%S")


def check_out_arg(out) -> None:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"--out {out} is a file, not a folder")
    if out.exists() and any(out.iterdir()):
        raise RunFolderError(f"--out {out} exists and is not empty: refusing to overwrite it "
                             f"(continue it with --resume {out}, or choose another folder)")


__all__ = ["Run", "RunFolderError", "Interrupted", "ConfigError", "default_out", "check_out_arg"]
