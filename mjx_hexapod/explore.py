"""Helpers for the notebooks: read a run folder, make a small run, fitness-landscape slices.

Every slice is one batched ``evaluate`` call (one ``vmap``-ed MJX program or
one native thread-pool call) over a grid of chromosomes derived from a gait;
the result keeps Eq. (2)'s three weighted terms beside the total.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from mjx_hexapod import kinematics
from mjx_hexapod.config import DEFAULT, Config, from_dict, override
from mjx_hexapod.task import evaluate
from mjx_hexapod.genome import Chromosome


@dataclasses.dataclass
class RunView:
    """A read-only view of a run folder: config, results (or None while it runs), metrics rows."""

    path: Path
    config: Config
    results: dict | None
    rows: list

    @property
    def finished(self) -> bool:
        return self.results is not None

    def gait(self, which: str = "source", index: int | None = None) -> Chromosome:
        """A best gait: ``which`` in source | target_transfer | target_scratch; best seed by default."""
        if self.results is None:
            raise RuntimeError(f"{self.path} has no results.json yet (the run is still going): "
                               "its best gaits are not final")
        g = self.results["best_gaits"][which] if "best_gaits" in self.results else self.results["source"]["best_gaits"]
        if index is None:
            finals = self._finals(which)
            index = int(np.argmax(finals))
        return Chromosome(jnp.asarray(g["postures"][index], jnp.float32), jnp.asarray(g["length"][index], jnp.int32))

    def _finals(self, which: str):
        r = self.results
        if which == "source":
            return [b[-1] for b in r["source"]["best"]]
        cond = "transfer" if which == "target_transfer" else "scratch"
        return [b[-1] for b in r["target"][cond]["best"]]


def load_run(path) -> RunView:
    """Read a run folder without writing to it; safe while the run is still writing.

    metrics.jsonl rows cut off by a concurrent write are skipped.
    """
    path = Path(path)
    meta = json.loads((path / "config.json").read_text())
    results = None
    if (path / "results.json").exists():
        try:
            results = json.loads((path / "results.json").read_text())
        except json.JSONDecodeError:
            results = None  # being written right now
    rows = []
    if (path / "metrics.jsonl").exists():
        for line in (path / "metrics.jsonl").read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return RunView(path, from_dict(meta["config"]), results, rows)


def small_run(out=None, preset: str = "smoke", backend: str = "native", **overrides) -> RunView:
    """Make a small complete run (source, transfer, target) and return its view."""
    from mjx_hexapod import cli, pipeline

    cfg = override(cli.preset_config(preset), overrides)
    out = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="mjx_hexapod_")) / "run"
    pipeline.Experiment.create(out, cfg, backend, progress=False, log=lambda *a: None).execute(handle_sigint=False)
    return load_run(out)


def _record(fit, shape) -> dict:
    """The four terms of Eq. (2) and, per cell, whether the rollout failed and why (``fitness.CAUSES``)."""
    from mjx_hexapod.fitness import CAUSES

    rec = {k: np.asarray(getattr(fit, k)).reshape(shape) for k in ("total", "heading", "posture", "distance")}
    counts = np.stack([np.asarray(getattr(fit, c)).reshape(shape) for c in CAUSES], -1)
    rec["failed"] = counts.sum(-1) > 0
    rec["cause"] = np.where(rec["failed"], np.asarray(CAUSES)[np.argmax(counts, -1)], "")
    return rec


def joint_slice(gait: Chromosome, posture: int, joints, n: int = 41, terrain: str = "flat", seed: int = 0,
                backend: str = "native", config: Config | None = None):
    """Fitness over two joint angles of one posture, each across its Table I range.

    ``joints``: two indices into the 18 angles (leg-major, e.g. ``(0, 1)`` = leg 1 joints 1 and 2);
    :func:`joint_index` names them by leg and joint. ``n = 41`` by default: 1,681 rollouts in one
    batched call (seconds on a GPU, about half a minute natively on 2 CPU cores).
    Returns ``(xs, ys, record)`` with ``record[name][n, n]`` (row: first joint, column: second) and
    ``record["failed"]`` / ``record["cause"]`` per cell.
    """
    config = config or DEFAULT
    lo, hi = kinematics.joint_limits(config)
    j1, j2 = joints
    xs, ys = np.linspace(lo[j1], hi[j1], n), np.linspace(lo[j2], hi[j2], n)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    p = np.broadcast_to(np.asarray(gait.postures), (n * n,) + gait.postures.shape).copy()
    p[:, posture, j1] = gx.ravel()
    p[:, posture, j2] = gy.ravel()
    batch = Chromosome(jnp.asarray(p), jnp.full((n * n,), int(gait.length), jnp.int32))
    return xs, ys, _record(evaluate(batch, terrain, seed, backend, config), (n, n))


def joint_index(leg: int, joint: int) -> int:
    """Index into a posture's 18 angles of ``joint`` (1..3) of ``leg`` (1..6), as the paper numbers them."""
    if not (1 <= leg <= 6 and 1 <= joint <= 3):
        raise ValueError(f"leg={leg}, joint={joint}: legs are 1..6, joints 1..3")
    return 3 * (leg - 1) + (joint - 1)


def duration_swing_slice(gait: Chromosome, durations, swings, terrain: str = "flat", seed: int = 0,
                         backend: str = "native", config: Config | None = None):
    """Fitness over posture duration (s) against a swing-amplitude factor on every joint-1 angle.

    The duration is a config field (it fixes the control schedule's shape), so
    each duration is one batched call over all swing factors.
    Returns ``record[name][len(durations), len(swings)]``.
    """
    config = config or DEFAULT
    lo, hi = kinematics.joint_limits(config)
    swings = np.asarray(swings, float)
    p = np.broadcast_to(np.asarray(gait.postures), (len(swings),) + gait.postures.shape).copy()
    p[..., 0::3] = np.clip(p[..., 0::3] * swings[:, None, None], lo[0], hi[0])
    batch = Chromosome(jnp.asarray(p, jnp.float32), jnp.full((len(swings),), int(gait.length), jnp.int32))
    rows = []
    for d in durations:
        cfg = override(config, {"control.posture_duration": float(d)})
        rows.append(_record(evaluate(batch, terrain, seed, backend, cfg), (len(swings),)))
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


def line_slice(a: Chromosome, b: Chromosome, n: int = 11, terrain: str = "flat", seed: int = 0,
               backend: str = "native", config: Config | None = None):
    """Fitness along the straight line ``(1 - t) a + t b`` between two gaits, ``t`` in [0, 1].

    Postures are blended row by row in the padded form; the cycle length is
    ``a``'s for ``t < 0.5`` and ``b``'s from there on (missing rows repeat the
    last posture of the shorter gait). Returns ``(ts, record[name][n])``.
    """
    ts = np.linspace(0.0, 1.0, n)

    def padded(c):
        p = np.asarray(c.postures).copy()
        k = int(c.length)
        p[k:] = p[k - 1]
        return p

    pa, pb = padded(a), padded(b)
    p = (1 - ts)[:, None, None] * pa + ts[:, None, None] * pb
    length = np.where(ts < 0.5, int(a.length), int(b.length)).astype(np.int32)
    batch = Chromosome(jnp.asarray(p, jnp.float32), jnp.asarray(length))
    return ts, _record(evaluate(batch, terrain, seed, backend, config or DEFAULT), (n,))
