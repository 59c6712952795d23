"""Shared fixtures. Importing mjx_hexapod first applies the jaxlib 0.10 CPU hang guard
(shared/MJX-NOTES.md) before jax starts; every test has a timeout (pyproject / pytest-timeout)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import dataclasses  # noqa: E402

import mjx_hexapod  # noqa: E402,F401
import jax  # noqa: E402
import pytest  # noqa: E402

from mjx_hexapod import _xla_guard  # noqa: E402
from mjx_hexapod.config import DEFAULT  # noqa: E402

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
