"""``control.mjx_impl="warp"``: MuJoCo Warp through MJX, against native MuJoCo (the reference)."""

import jax
import numpy as np
import pytest

from conftest import load_benchmark

import mjx_hexapod as mh
from mjx_hexapod import rollout, task as task_mod
from mjx_hexapod.config import ConfigError, override

pytestmark = pytest.mark.timeout(600)


def test_the_implementation_is_validated_and_a_missing_warp_named(monkeypatch):
    with pytest.raises(ConfigError, match=r"control\.mjx_impl.*'jax' or 'warp'"):
        override(mh.DEFAULT, {"control.mjx_impl": "cuda"})
    monkeypatch.setattr(rollout, "warp_available", lambda: False)
    with pytest.raises(ConfigError, match=r"control\.mjx_impl='warp' needs the warp-lang package"):
        task_mod.HexapodTask("flat", 0, override(mh.DEFAULT, {"control.mjx_impl": "warp"}), backend="mjx")


def _torso_paths(terrain, config, impls):
    return load_benchmark("warp_agreement").torso_paths(terrain, config, impls)


@pytest.mark.skipif(not rollout.warp_available(), reason="warp-lang is not installed (pip install 'mjx_hexapod[warp]')")
def test_warp_walks_the_tripod_as_native_mujoco_does_on_both_terrains():
    # One second of the tripod's walk: on the blocks MuJoCo Warp follows native MuJoCo to 0.7 mm (this
    # CPU), the JAX implementation to 1.2 mm; on flat ground to 6 mm (benchmarks/warp_agreement.py). Before the proxies' world
    # poses went into Warp's data it walked on the blocks as on flat ground, 9 cm off by the second.
    config = override(mh.DEFAULT, {"control.episode_time": 1.0})
    rough = _torso_paths("rough", config, ("native", "warp"))
    flat = _torso_paths("flat", config, ("native", "warp"))
    assert np.abs(rough["warp"] - rough["native"]).max() < 0.005
    assert np.abs(flat["warp"] - flat["native"]).max() < 0.015
    # the blocks are felt: the walk on them is not the walk on flat ground
    assert np.abs(rough["warp"][:, :2] - flat["warp"][:, :2]).max() > 0.03


def test_the_worlds_of_a_call_count_the_enclosing_vmaps():
    # Warp keeps the contacts of all worlds of a call in one buffer, sized from this count: the pipeline's
    # vmap over runs multiplies the rollouts of one evaluation
    seen = []

    def inner(q):
        seen.append(rollout._worlds(q))
        return q.sum()

    q = jax.numpy.ones((2, 3, 5, 7))
    jax.jit(inner)(q[0, 0])
    jax.vmap(inner)(q[0])
    jax.vmap(jax.vmap(inner))(q)
    jax.vmap(inner, in_axes=1)(q[0].transpose(1, 0, 2))
    # a vmap that maps something else (the report's terrains: the model) multiplies the worlds too
    jax.vmap(lambda t: inner(q[0, 0]) + t)(jax.numpy.ones(4))
    jax.jit(jax.vmap(jax.vmap(lambda t, qq: inner(qq) + t, in_axes=(0, None)), in_axes=(None, 0)))(
        jax.numpy.ones(4), q[0])
    assert seen == [5, 15, 30, 15, 20, 60]


@pytest.mark.skipif(not rollout.warp_available(), reason="warp-lang is not installed (pip install 'mjx_hexapod[warp]')")
def test_no_prefetch_threads_on_warp(monkeypatch, tmp_path):
    # Warp's JAX binding numbers each traced call from one unlocked counter: threads tracing at once could
    # share it, so a Warp run makes its programs ready in its own thread, asked or not
    from mjx_hexapod.pipeline import Experiment

    monkeypatch.setenv("MJX_HEXAPOD_PREFETCH", "1")
    exp = Experiment.create(tmp_path / "run", override(mh.DEFAULT, {"control.mjx_impl": "warp"}), backend="mjx")
    assert exp.prefetch() == []


@pytest.mark.skipif(not rollout.warp_available(), reason="warp-lang is not installed (pip install 'mjx_hexapod[warp]')")
def test_warp_on_every_block_follows_native_mujoco():
    # no window: every block a geom of the world (terrain.mjx_collision all), as native MuJoCo's model has
    # them; 6.9e-4 m over one second on this CPU
    config = override(mh.DEFAULT, {"control.episode_time": 1.0, "terrain.mjx_collision": "all"})
    paths = _torso_paths("rough", config, ("native", "warp"))
    assert np.abs(paths["warp"] - paths["native"]).max() < 0.005
