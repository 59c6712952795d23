"""Traced programs kept on disk (``jax.export``), so a repeated or resumed run skips tracing and lowering.

JAX's persistent compilation cache (:func:`mjx_hexapod.pipeline.enable_compilation_cache`) keeps XLA's
compiled programs, not the Python tracing and the lowering to StableHLO that come before the cache is
even asked: for each of a run's big MJX programs (a task's initial evaluation, its chunk of generations)
that is 6-14 s on a 2-core CPU, every time a process starts. :class:`StoredProgram` is ``jax.jit`` with
a second cache in front: the first call exports the traced program (``jax.export``), writes it to
``<compilation cache>/exported/<key>.pkl`` and runs it; a later process with the same key reads it and
only lowers a call of it (a fraction of a second), which the compilation cache then finds compiled.

The key covers everything the program depends on: the function's name and the values it closes over
(``static``, e.g. the config and the number of generations), the arguments' tree structure with its
static data (pickled: the config inside a task, the MJX model's static fields) and every leaf's shape,
dtype and weak type, the platform and device kind, the versions of jax, jaxlib, mujoco and mujoco-mjx,
and a hash of this package's source files. A change to any of them is a new key, so a stale program is
never run; old files are only disk space.

:meth:`StoredProgram.prefetch` makes a program ready ahead of its first call, from the arguments' shapes
(read, or traced and stored, and compiled), so that threads can do it while the run does other work
(:meth:`mjx_hexapod.pipeline.Experiment.prefetch`).

Off (plain ``jax.jit``) where a program cannot be exported or should not be: programs with host
callbacks (the native backend), arguments spread over several devices, no compilation cache folder,
or ``MJX_HEXAPOD_EXPORT=0``. A program that fails to export (a callback, or a custom call
without a stability guarantee) leaves ``<key>.unexportable`` with the reason, and later processes go
straight to ``jax.jit``. Results are the same bit for bit as the jitted function's
(``tests/test_parallel.py``).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import os
import pickle
import threading
import time
from pathlib import Path

import jax

VERSION = 1  # of the file layout below

_WAITS = {"seconds": 0.0, "calls": 0}  # calls that waited for a prefetch of their program, and how long
_WAITS_LOCK = threading.Lock()


def _waited(seconds: float) -> None:
    with _WAITS_LOCK:
        _WAITS["seconds"] += seconds
        _WAITS["calls"] += 1


def prefetch_waits() -> dict:
    """``{"seconds", "calls"}``: how long this process's calls of stored programs stood waiting for a
    :meth:`StoredProgram.prefetch` of the same program to finish (the part of a prefetched compilation the
    run still paid; ``benchmarks/compile_time.py`` adds it to the compilations on the run's own thread)."""
    with _WAITS_LOCK:
        return dict(_WAITS)


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """sha256 of this package's source files (names and contents) and the versions a run records
    (:func:`mjx_hexapod.store.versions`: jax, jaxlib, mujoco, mujoco-mjx, ...)."""
    from mjx_hexapod.store import versions

    h = hashlib.sha256()
    root = Path(__file__).parent
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    h.update(repr(sorted(versions().items())).encode())
    return h.hexdigest()


def keep_file(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (a reader sees the old file or the whole new one); a read-only
    or full cache folder keeps nothing, and the run goes on."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError:
        pass


def folder() -> Path | None:
    """``<compilation cache>/exported``, or None where stored programs are off."""
    if os.environ.get("MJX_HEXAPOD_EXPORT", "1") == "0":
        return None
    cache = jax.config.jax_compilation_cache_dir
    return Path(cache) / "exported" if cache else None


def value_bytes(obj) -> bytes:
    """``obj`` pickled without pickle's memo, so equal values give equal bytes whether or not they are one
    object: pickle writes an object it has seen before as a back-reference, so a fresh run's config (the
    code's own ``"mjx"`` string twice) and a resumed run's (two equal strings read back) pickled apart, and
    the resumed run traced its evaluation again. A cycle raises ValueError."""
    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.fast = True  # no memo
    pickler.dump(obj)
    return buf.getvalue()


def _aval(x):
    """Shape, dtype and weak type of an array or a ``jax.ShapeDtypeStruct``."""
    return jax.typeof(x) if hasattr(jax, "typeof") else jax.core.get_aval(x)


def _call_spec(x):
    """``jax.ShapeDtypeStruct`` of a call's leaf, placed as the leaf is: committed arrays with their sharding."""
    if isinstance(x, jax.ShapeDtypeStruct):
        return x
    a = _aval(x)
    committed = getattr(x, "committed", False)
    return jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type, sharding=x.sharding if committed else None)


def _leaf_spec(x) -> tuple:
    aval = _aval(x)
    return tuple(aval.shape), str(aval.dtype), bool(getattr(aval, "weak_type", False))


def _one_device(leaves) -> bool:
    for x in leaves:
        sharding = getattr(x, "sharding", None)
        if sharding is not None and len(sharding.device_set) > 1:
            return False
    return True


def _named(fn, name: str):
    """``fn``, or for a lambda a wrapper named ``name``: JAX names a program after its function, and the
    compile log and ``benchmarks/compile_time.py`` should say which program took the time."""
    if getattr(fn, "__name__", "") != "<lambda>":
        return fn

    def named(*args):
        return fn(*args)

    named.__name__ = named.__qualname__ = name
    return named


class StoredProgram:
    """``jax.jit(fn, donate_argnums)`` whose traced program is kept on disk between processes.

    ``name`` and ``static`` (any picklable value: what ``fn`` closes over) enter the key; so do the
    arguments' structure and shapes, as for ``jax.jit``. ``when(*args)``: whether this call may be
    stored (e.g. only for an MJX task: a native one's host callbacks cannot be exported, and trying
    would trace the program twice). ``stats`` counts the calls that exported a
    program (``exported``), read one (``loaded``) or fell back to ``jax.jit`` (``jitted``).
    """

    def __init__(self, fn, name: str, static=None, donate_argnums: tuple = (), when=None):
        self.fn, self.name, self.when = fn, name, when
        self.donate_argnums = tuple(donate_argnums)
        self._jit = jax.jit(_named(fn, name), donate_argnums=self.donate_argnums)
        self._static_bytes = value_bytes(static)
        self._calls: dict = {}  # key -> (jitted call of the exported program, output tree structure)
        self._off: set = set()  # keys that cannot be exported
        self._locks: dict = {}  # key -> lock held while one thread reads, stores or prefetches that program
        self._locks_lock = threading.Lock()
        self.stats = {"exported": 0, "loaded": 0, "jitted": 0, "prefetched": 0}

    def _cache_size(self) -> int:
        """Compiled executables behind this program (``jax.jit``'s count, over every path)."""
        return self._jit._cache_size() + sum(call._cache_size() for call, _ in self._calls.values())

    def key(self, treedef, leaves) -> str:
        h = hashlib.sha256()
        dev = jax.devices()[0]
        for part in (f"v{VERSION}", self.name, code_hash(), dev.platform, getattr(dev, "device_kind", ""),
                     repr(self.donate_argnums)):
            h.update(part.encode() + b"\0")
        h.update(self._static_bytes)
        h.update(value_bytes(treedef))
        h.update(repr([_leaf_spec(x) for x in leaves]).encode())
        return h.hexdigest()[:40]

    def __call__(self, *args):
        leaves, treedef = jax.tree.flatten(args)
        entry = self._stored(args, leaves, treedef)
        if entry is None:
            self.stats["jitted"] += 1
            return self._jit(*args)
        call, out_tree = entry
        return jax.tree.unflatten(out_tree, call(*leaves))

    def _stored(self, args, leaves, treedef):
        """``(jitted call, output tree)`` of the stored program for these arguments, or None for ``jax.jit``."""
        if self.when is not None and not self.when(*args):
            return None
        where, key = self._store_key(leaves, treedef)
        if key is None:
            return None
        lock = self._lock(key)
        if not lock.acquire(blocking=False):  # a prefetch of this program (below) finishes first: one read,
            t0 = time.perf_counter()           # one compilation; the call's wait for it is timed
            lock.acquire()
            _waited(time.perf_counter() - t0)
        try:
            return self._entry(key, where, treedef, leaves)
        finally:
            lock.release()

    def _store_key(self, leaves, treedef) -> tuple:
        """``(folder, key)`` where these arguments' program may be stored, or ``(None, None)``: no cache
        folder, arguments on several devices, or static data that cannot be pickled."""
        where = folder()
        if where is None or not _one_device(leaves):
            return None, None
        try:
            return where, self.key(treedef, leaves)
        except (pickle.PicklingError, TypeError, AttributeError, ValueError):  # static data not picklable
            # (ValueError: a cycle, which pickling without the memo cannot write)
            return None, None

    def _entry(self, key: str, where: Path, treedef, leaves):
        """The stored program of ``key``: kept from before, read from ``where``, or traced and stored there;
        None where it cannot be exported. Called with the key's lock held."""
        if key not in self._calls and key not in self._off:
            path = where / f"{key}.pkl"
            if path.with_suffix(".unexportable").exists():
                self._off.add(key)  # an earlier process found it cannot be exported: do not trace it twice
            else:
                entry = self._load(path, treedef) or self._export(path, treedef, leaves, key)
                if entry is not None:
                    self._calls[key] = entry
        return self._calls.get(key)

    def _lock(self, key: str) -> threading.Lock:
        with self._locks_lock:
            return self._locks.setdefault(key, threading.Lock())

    def prefetch(self, *args) -> bool:
        """Make the program for arguments shaped like ``args`` (arrays, or ``jax.ShapeDtypeStruct`` leaves
        where the arrays do not exist yet) ready before its first call: read the stored program, or trace and
        store it where none is stored yet (a first run), and compile it (in a repeated run a read of the
        compilation cache). Where the call would not store it (several devices, no cache folder,
        ``MJX_HEXAPOD_EXPORT=0``, not exportable) it compiles ``jax.jit``'s own program instead. Either way
        the first call with such arguments then finds it compiled and runs at once, with the numbers it would
        have computed otherwise.

        For threads started before the run needs its programs (:meth:`mjx_hexapod.pipeline.Experiment.prefetch`):
        tracing, compilation and reads then overlap the run's own work and each other instead of standing
        before each call in turn. Returns whether it compiled a program (False where ``when`` says no).

        JAX compiles a program once per placement of its arguments: a committed array (``jax.device_put``, a
        previous program's output) is another call than an uncommitted one of the same shape. So each leaf
        here must be placed as the call's will be: an array as it is, a ``jax.ShapeDtypeStruct`` with a
        ``sharding`` for a committed argument and without for an uncommitted one (a fresh ``jnp`` result).
        A leaf placed otherwise costs only this prefetch: the call then compiles (reads) its own."""
        return self._ready(args, compile=True)

    def trace(self, *args) -> bool:
        """As :meth:`prefetch`, without compiling: the program for arguments shaped like ``args`` traced (or
        read) and lowered, which the first call then finds done. On MuJoCo Warp, whose binding numbers each
        traced call in the order of tracing (the number is in the program, so in its cache key),
        :meth:`mjx_hexapod.pipeline.Experiment.trace_warp_programs` traces a run's programs this way in one
        fixed order before anything else, so that they are the same programs in every process."""
        return self._ready(args, compile=False)

    def _ready(self, args, compile: bool) -> bool:
        if self.when is not None and not self.when(*args):
            return False
        leaves, treedef = jax.tree.flatten(args)
        where, key = self._store_key(leaves, treedef)
        with self._lock(key) if key is not None else contextlib.nullcontext():
            entry = None if key is None else self._entry(key, where, treedef, leaves)
            if entry is not None:
                lowered = entry[0].lower(*map(_call_spec, leaves))
            else:  # not stored, or not exportable: the call goes through jax.jit
                lowered = self._jit.lower(*args)
            if compile:
                lowered.compile()
                self.stats["prefetched"] += 1
        return True

    def _donated_leaves(self, treedef) -> tuple:
        """Leaf indices of the donated arguments (the flattened arguments are one tuple)."""
        sizes = [c.num_leaves for c in treedef.children()]
        starts = [sum(sizes[:i]) for i in range(len(sizes))]
        return tuple(j for i in self.donate_argnums for j in range(starts[i], starts[i] + sizes[i]))

    def _wrap(self, exported, out_tree, treedef):
        call = _named(lambda *leaves: exported.call(*leaves), f"{self.name}_stored")
        return jax.jit(call, donate_argnums=self._donated_leaves(treedef)), out_tree

    def _load(self, path: Path, treedef):
        if not path.exists():
            return None
        try:
            with open(path, "rb") as f:
                blob, out_tree = pickle.load(f)
            exported = jax.export.deserialize(bytearray(blob))
        except Exception:  # a truncated or foreign file: export again (and overwrite it)
            return None
        self.stats["loaded"] += 1
        return self._wrap(exported, out_tree, treedef)

    def _export(self, path: Path, treedef, leaves, key):
        out_tree = []

        def flat(*flat_args):
            out = self.fn(*jax.tree.unflatten(treedef, flat_args))
            out_leaves, tree = jax.tree.flatten(out)
            out_tree.append(tree)
            return out_leaves

        try:
            exported = jax.export.export(jax.jit(flat))(*leaves)
            blob = exported.serialize()
        except (ValueError, NotImplementedError, TypeError, ImportError) as err:
            # host callbacks (the native simulator), custom calls without a stability guarantee, effects, or
            # no flatbuffers: not exportable; a marker spares later processes the try (and its second trace)
            self._off.add(key)
            if not isinstance(err, ImportError):  # a missing flatbuffers is this machine's, not the program's
                keep_file(path.with_suffix(".unexportable"), f"{type(err).__name__}: {err}"[:2000].encode())
            return None
        keep_file(path, pickle.dumps((bytes(blob), out_tree[0])))
        self.stats["exported"] += 1
        return self._wrap(exported, out_tree[0], treedef)
