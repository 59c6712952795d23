"""Shared fixtures. Importing mjx_hexapod first applies the jaxlib 0.10 CPU hang guard
(shared/MJX-NOTES.md) before jax starts; every test has a timeout (pyproject / pytest-timeout)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# XLA's backend (LLVM) optimisations off for the suite and the scripts it starts: the tests are mostly
# compilation (short rollouts, tiny batches); the MGG toy's program compiles in 3 s instead of 15 s on one
# core, and the suite takes 441 s instead of 671 s from a fresh clone on 2 cores (README, "Run the tests").
# Every comparison inside the suite is between programs compiled alike. The numbers a user's run gives are
# those of XLA's defaults, which test_legacy_smoke_run_is_bit_identical checks bit for bit against stored
# curves (its script runs with script_env(full_opt=True)); MJX_HEXAPOD_TEST_FULL_OPT=1 runs the whole
# suite at the defaults.
FAST_COMPILE = "--xla_backend_optimization_level=0"
XLA_FLAGS_AS_GIVEN = os.environ.get("XLA_FLAGS", "")
if os.environ.get("MJX_HEXAPOD_TEST_FULL_OPT", "0") != "1" and FAST_COMPILE not in XLA_FLAGS_AS_GIVEN:
    os.environ["XLA_FLAGS"] = f"{XLA_FLAGS_AS_GIVEN} {FAST_COMPILE}".strip()

import dataclasses  # noqa: E402

import mjx_hexapod  # noqa: E402,F401
import jax  # noqa: E402
import pytest  # noqa: E402

from mjx_hexapod import _xla_guard  # noqa: E402
from mjx_hexapod.config import DEFAULT  # noqa: E402


def _one_core_per_worker():
    """Under pytest-xdist (``-n 2``) each worker gets a core of its own, before XLA starts a thread: two
    processes then never share a core, and each one's XLA pool runs on one core, where the jaxlib 0.10 MJX
    rollouts always finished (``mjx_hexapod/_xla_guard.py``, item 2). Subprocesses a test starts inherit it.

    Returns the core, or None where it does not pin (no xdist, one worker, fewer cores than workers)."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if not worker.startswith("gw") or count < 2 or not os.path.isdir("/proc/self/task"):
        return None
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < count:
        return None
    core = cores[int(worker[2:]) % len(cores)]
    _xla_guard.pin_threads({core})  # this thread, and the ones xdist's worker started before this file ran
    return core


PINNED_CORE = _one_core_per_worker()

jax.config.update("jax_compilation_cache_dir", os.path.join(os.path.dirname(__file__), "..", ".jax_cache"))


def pytest_report_header(config):
    return f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r} (hang guard active: {_xla_guard.ACTIVE})"


def short(config=DEFAULT, episode=0.5, settle=0.2, **control):
    return config.replace(control=dataclasses.replace(config.control, episode_time=episode, settle_time=settle, **control))


@pytest.fixture(scope="session")
def short_config():
    """0.2 s settle + 0.5 s walk: cheap rollouts for tests."""
    return short()


@pytest.fixture(scope="session")
def parity_config():
    """Converged solver (10 Newton iterations), so MJX and native solve the same problem."""
    return short(solver_iterations=10, ls_iterations=10)


ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
SMOKE = ["--preset", "smoke", "--backend", "native", "--no-progress"]


def load_benchmark(name: str):
    """The module of ``benchmarks/NAME.py`` (the benchmarks are scripts, not a package)."""
    import importlib.util

    path = os.path.join(ROOT, "benchmarks", f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (a coordinator for test processes)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def script_env(full_opt: bool = False):
    """The environment of a script run by a test: this checkout first on the path, unbuffered output;
    ``full_opt``: XLA's default optimisations, as a user's run has them (not the suite's FAST_COMPILE)."""
    e = dict(os.environ)
    if full_opt:
        e["XLA_FLAGS"] = " ".join(f for f in e.get("XLA_FLAGS", "").split() if f != FAST_COMPILE)
    e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
    e["PYTHONUNBUFFERED"] = "1"
    return e


class Processes:
    """A script started as ``n`` processes of one run (``--coordinator-address/--num-processes/--process-id``
    added where ``n`` > 1), each pinned to its own core, its output in files under ``logs`` (no pipe to
    fill; a failure shows every process's log): the two-process tests of the pipeline and the study."""

    def __init__(self, logs, tag: str, argv, n: int):
        import subprocess

        self.logs, self.tag, self.n = logs, tag, n
        port, self.procs = free_port(), []
        logs.mkdir(parents=True, exist_ok=True)
        for k in range(n):
            extra = [] if n == 1 else ["--coordinator-address", f"127.0.0.1:{port}", "--num-processes", str(n),
                                       "--process-id", str(k)]
            with open(logs / f"{tag}{k}.out", "w") as o, open(logs / f"{tag}{k}.err", "w") as e:
                self.procs.append(subprocess.Popen(["taskset", "-c", str(k % os.cpu_count()), *argv, *extra],
                                                   stdout=o, stderr=e, env=script_env(), cwd=ROOT))

    def wait_for_rows(self, metrics, rows: int, limit: float = 900) -> bool:
        """Whether ``metrics`` (a metrics.jsonl) reached ``rows`` lines while every process ran."""
        import time

        deadline = time.time() + limit
        while not (metrics.exists() and len(metrics.read_text().splitlines()) >= rows):
            if time.time() > deadline or any(p.poll() is not None for p in self.procs):
                return False
            time.sleep(0.5)
        return True

    def finish(self, timeout: float = 900):
        """Wait for every process (kill one past ``timeout``): ``([(stdout, stderr)] a process, [rc])``."""
        import subprocess

        for p in self.procs:
            try:
                p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        return ([((self.logs / f"{self.tag}{k}.out").read_text(), (self.logs / f"{self.tag}{k}.err").read_text())
                 for k in range(self.n)], [p.returncode for p in self.procs])

    @staticmethod
    def tails(res) -> str:
        return "\n".join(f"--- process {k} stderr ---\n{r[1][-2500:]}" for k, r in enumerate(res))


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """One ``experiments/transfer.py --preset smoke`` run, shared by the experiment, study and notebook tests:
    ``(run folder, CompletedProcess)``."""
    import subprocess
    import sys
    out = tmp_path_factory.mktemp("ref") / "run"
    p = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "transfer.py"), *SMOKE, "--out", str(out)],
                       capture_output=True, text=True, timeout=300, env=script_env(), cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, p
