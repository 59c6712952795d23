"""A run folder: config, metrics rows, checkpoints, results; nothing about how the run computes.

One folder holds everything of a run:

* ``config.json``: the config, package versions, device, backend, tasks, git commit;
* ``metrics.jsonl``: a row per block (task, generation, evaluations, per-run best/mean, failures by cause);
* ``checkpoints/``: orbax ``CheckpointManager`` steps (saved asynchronously: the
  next block runs while the previous checkpoint is written);
* ``results.json``, figures, ``phases.md``, videos (written by :mod:`mjx_hexapod.writers`).

A store never overwrites a user's files: :meth:`RunStore.create` refuses a
non-empty folder, and unreadable checkpoints are moved aside, not deleted.
"""

from __future__ import annotations

import json
import platform
import shutil
import subprocess
import time
from importlib import metadata
from pathlib import Path

from mjx_hexapod.config import Config, from_dict

PACKAGES = ("mjx_hexapod", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "orbax-checkpoint")


class RunFolderError(RuntimeError):
    """The run folder cannot be used as asked (exists, not a run folder, another config)."""


def versions() -> dict:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        return subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5, close_fds=False).stdout.strip() or None  # spawned, not forked
    except (OSError, subprocess.SubprocessError):
        return None


def _listing(path: Path, limit: int = 5) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())
    more = f", ... ({len(names)} entries)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def check_new_folder(out) -> None:
    """Refuse ``--out`` that is a file or a non-empty folder, saying what is there."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"--out {out} is a file, not a folder")
    if out.exists() and any(out.iterdir()):
        if (out / "config.json").exists():
            raise RunFolderError(f"--out {out} already holds a run (config.json is there): refusing to overwrite it; "
                                 f"continue it with --resume {out}, or choose another folder")
        raise RunFolderError(f"--out {out} exists and is not empty (it holds {_listing(out)}) and is not a run "
                             "folder: refusing to overwrite it; choose another folder")


def read_metadata(out) -> dict:
    """A run folder's config.json; :class:`RunFolderError` saying what is wrong otherwise."""
    out = Path(out)
    if not out.exists():
        raise RunFolderError(f"--resume {out}: no such folder")
    if not out.is_dir():
        raise RunFolderError(f"--resume {out}: a file, not a run folder")
    path = out / "config.json"
    if not path.exists():
        what = _listing(out) if any(out.iterdir()) else "nothing"
        raise RunFolderError(f"--resume {out}: not a run folder (no config.json; it holds {what})")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise RunFolderError(f"--resume {out}: config.json is not valid JSON ({err})") from None


class RunStore:
    """Files of one run folder (see the module docstring)."""

    def __init__(self, path, meta: dict):
        self.path = Path(path)
        self.meta = meta
        self.config: Config = from_dict(meta["config"])
        self._manager = None

    # ------------------------------------------------------------ folder
    @classmethod
    def create(cls, out, config: Config, backend: str, tasks, device: str) -> "RunStore":
        out = Path(out)
        check_new_folder(out)
        out.mkdir(parents=True, exist_ok=True)
        meta = {"config": config.to_dict(), "backend": backend, "tasks": list(tasks), "versions": versions(),
                "device": device, "python": platform.python_version(), "git_commit": git_commit(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        (out / "config.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        return cls(out, meta)

    @classmethod
    def open(cls, out) -> "RunStore":
        return cls(out, read_metadata(out))

    def version_differences(self) -> dict:
        now = versions()
        return {k: (self.meta["versions"].get(k), v) for k, v in now.items() if self.meta["versions"].get(k) != v}

    # ----------------------------------------------------------- metrics
    @property
    def metrics_path(self) -> Path:
        return self.path / "metrics.jsonl"

    def append_metrics(self, row: dict) -> None:
        with open(self.metrics_path, "a") as fh:
            fh.write(json.dumps(row) + "\n")

    def read_metrics(self) -> list[dict]:
        """Rows of metrics.jsonl; a row cut off by a kill is skipped."""
        if not self.metrics_path.exists():
            return []
        rows = []
        for line in self.metrics_path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return rows

    def keep_metrics(self, keep) -> None:
        """Rewrite metrics.jsonl with the rows for which ``keep(row)`` holds (no row twice after a resume)."""
        rows = [r for r in self.read_metrics() if keep(r)]
        self.metrics_path.write_text("".join(json.dumps(r) + "\n" for r in rows))

    def drop_metrics(self) -> None:
        self.metrics_path.unlink(missing_ok=True)

    # ------------------------------------------------------- checkpoints
    @property
    def manager(self):
        if self._manager is None:
            import orbax.checkpoint as ocp

            import jax

            # with several processes only process 0 checkpoints (the gathered state, numpy leaves; orbax
            # writes those from process 0 alone): a manager of that process, which waits for no other
            me = jax.process_index()
            multi = {} if jax.process_count() == 1 else {"multiprocessing_options": ocp.options.MultiprocessingOptions(
                primary_host=me, active_processes={me}, barrier_sync_key_prefix=f"process{me}")}
            opts = ocp.CheckpointManagerOptions(max_to_keep=self.config.experiment.keep_checkpoints, create=True,
                                                enable_async_checkpointing=True, **multi)
            self._manager = ocp.CheckpointManager((self.path / "checkpoints").resolve(), options=opts)
        return self._manager

    def save(self, step: int, tree: dict) -> None:
        """Start saving ``tree`` (numpy leaves) as checkpoint ``step``; returns before the write ends."""
        import orbax.checkpoint as ocp

        self.manager.wait_until_finished()
        self.manager.save(step, args=ocp.args.StandardSave(tree), force=True)

    def wait(self) -> None:
        if self._manager is not None:
            self._manager.wait_until_finished()

    def restore_latest(self, templates, log=print, set_aside: bool = True):
        """The newest readable checkpoint as ``(step, tree)``, trying each of ``templates`` (tree shapes);
        unreadable checkpoints are moved to ``corrupt_checkpoints/`` (left where they are with
        ``set_aside=False``: reading another run's folder). ``None`` if there is none."""
        import orbax.checkpoint as ocp

        bad = []
        try:
            for step in sorted(self.manager.all_steps(), reverse=True):
                tree, errors = None, []
                for template in templates:
                    try:
                        tree = self.manager.restore(step, args=ocp.args.StandardRestore(template))
                        break
                    except Exception as err:  # noqa: BLE001 - unreadable: try the next shape, then an older step
                        errors.append(f"{type(err).__name__}: {str(err)[:200]}")
                if tree is None:
                    log(f"checkpoint {step} is incomplete or corrupt ({errors[-1]}); falling back to an older one")
                    bad.append(step)
                    continue
                return step, tree
            return None
        finally:
            if set_aside:
                self._set_aside(bad)

    def _set_aside(self, steps) -> None:
        if not steps:
            return
        self.wait()
        self._manager.close()
        self._manager = None
        dest = self.path / "corrupt_checkpoints"
        dest.mkdir(exist_ok=True)
        for step in steps:
            src = self.path / "checkpoints" / str(step)
            if src.exists():
                shutil.move(str(src), str(dest / f"{step}-{int(time.time())}"))

    # ------------------------------------------------------------ results
    def update_meta(self, **fields) -> None:
        """Add ``fields`` to config.json (what the run is built on, e.g. a shared source task)."""
        self.meta.update(fields)
        (self.path / "config.json").write_text(json.dumps(self.meta, indent=2, sort_keys=True))

    def write_json(self, name: str, obj) -> Path:
        path = self.path / name
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(obj, indent=2))
        tmp.replace(path)
        return path

    def close(self) -> None:
        if self._manager is not None:
            self._manager.wait_until_finished()
            self._manager.close()
            self._manager = None
