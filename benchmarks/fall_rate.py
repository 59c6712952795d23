"""How often the reported best target gaits of runs fall, on starts none of the runs saw, scored alike.

    python benchmarks/fall_rate.py runs/a/default runs/b/default [--starts 16] [--terrains 2] [--backend native]
        [--json OUT.json]

For each run folder, the best target gaits of both groups (``results.json`` ``best_gaits``: the
validated gaits where the run validated) are simulated (natively, or with ``--backend mjx`` on the other
backend: the same starts, the same terrains) on the run's target terrain from
``--starts`` x E fresh perturbed starts, and on ``--terrains`` unseen rough terrains (the run's seed
+ 1000 on: neither the run nor its fidelity check simulated them) from ``--starts`` starts each. The
starts come from one fixed key (``--key``), the same for every run, and every run's gaits are scored
with the mean over rollouts (failed rollouts at ``fitness.worst``) whatever fitness the run itself
optimised (``fitness.aggregate``), so runs that optimised different fitnesses are compared on one
scale. Prints per run and group: mean fitness, failed rollouts, gaits with at least one fall,
failures by cause; and per look, over both groups, whether the gaits fall on the same starts
(``shared_starts``: pairs of gaits falling on one start against their number if each gait's falls lay
on starts of their own, with a permutation p), and whether the gaits that fall are the fast ones
(``falls_and_speed``: the mean of the rollouts that did not fail against the fall rate), and how the
fallen rollouts went over (``fall_axes``: backward, forward or sideways, when the tilt began and how long
it took to turn upside down), and how many rollouts tilted far and recovered (``near_falls``: past 40, 50,
60 degrees, and whether the gaits that do it are the ones that fall).

``--physics '{"robot.kp": 6.0}'`` simulates the same gaits with config fields changed (the run's config
otherwise), to ask how much of the falling a physical setting makes, gait by gait against the run's own
physics (two ``--json`` files compared as below).

With two or more runs it also compares each run with the first, paired by seed and group (the i-th
gait of one run against the i-th of the other): the exact Wilcoxon signed-rank test
(``metrics.paired_test``) of the per-gait fall rates (failed / rollouts) and of the per-gait mean
fitness, for each look. A ``.json`` written by ``--json`` can stand for its runs, so a comparison
of kept results needs no simulation:

    python benchmarks/fall_rate.py docs/data/cpu-fall-averse/mean/fall_rate64.json \
        docs/data/cpu-fall-averse/min/fall_rate64.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)

import jax
import numpy as np
from scipy.stats import spearmanr

from mjx_hexapod.analysis import gaits_from_records
from mjx_hexapod.config import DEFAULT, ConfigError, override
from mjx_hexapod.evaluation import drop_stats, relative_drop
from mjx_hexapod.fitness import CAUSES, torso_axes
from mjx_hexapod.genome import posture_steps
from mjx_hexapod.metrics import paired_test
from mjx_hexapod.store import RunStore
from mjx_hexapod.task import HexapodTask

GROUPS = ("target_transfer", "target_scratch")
LOOKS = ("fresh starts", "unseen terrains")
KEY = 20261216  # one set of starts for every run compared


def score(run_dir: Path, starts: int, terrains: int, key: int = KEY, backend: str = "native",
          physics: dict | None = None) -> dict:
    store = RunStore.open(run_dir)
    cfg = override(store.config, {"fitness.aggregate": "mean", **(physics or {})})
    res = json.loads((run_dir / "results.json").read_text())
    e = cfg.fitness.samples
    seeds = [cfg.experiment.terrain_seed] + [cfg.experiment.terrain_seed + 1000 + i for i in range(terrains)]
    out = {"run": str(run_dir), "aggregate_optimised": store.config.fitness.aggregate, "worst": cfg.fitness.worst,
           "samples": e, "backend": backend, "starts": starts, "terrain_seeds": seeds, "key": key,
           "physics": dict(physics or {}), "groups": {}}
    best = [res["best_gaits"][group] for group in GROUPS]
    bounds = np.cumsum([0] + [len(g["length"]) for g in best])
    # both groups in one call a terrain: every gait of a call starts from the same starts (common random numbers)
    gaits = gaits_from_records(*best)
    per_terrain, quats = [], []  # per terrain: per-rollout Fitness [gaits, rollouts], torso quaternions
    for i, seed in enumerate(seeds):
        task = HexapodTask("rough", seed, cfg, backend=backend)
        n = starts * e if i == 0 else starts
        traj, per = task.trajectories(gaits, jax.random.fold_in(jax.random.key(key), i), samples=n, perturb=True)
        per_terrain.append(jax.tree.map(np.asarray, per))
        quats.append(np.asarray(traj.body_quat))
    for gi, (group, g) in enumerate(zip(GROUPS, best)):
        sl = slice(bounds[gi], bounds[gi + 1])  # this group's gaits
        rows = {}
        for name, pts in zip(LOOKS, (per_terrain[:1], per_terrain[1:])):
            if not pts:
                continue
            total = np.concatenate([p.total[sl] for p in pts], -1)  # [gaits, rollouts]
            fails = np.concatenate([p.failures[sl] for p in pts], -1)
            rows[name] = {
                "mean_fitness": float(total.mean()),
                "gait_means": total.mean(-1).round(4).tolist(),
                "rollouts": int(fails.size), "failed": int(fails.sum()), "gait_failed": fails.sum(-1).tolist(),
                "gaits_with_a_fall": int((fails.sum(-1) > 0).sum()), "gaits": int(fails.shape[0]),
                "causes": {c: int(sum(getattr(p, c)[sl].sum() for p in pts)) for c in CAUSES},
            }
        # reported: the validated score; a run that did not validate reports its GA fitness
        out["groups"][group] = {"reported_fitness": g.get("fitness", g.get("ga_fitness")), **rows}
    # per look, every gait's rollouts over its terrains: [gaits, rollouts] failures and falls, torso quaternions
    looks = {name: (pts, np.concatenate([p.failures for p in pts], -1), np.concatenate(q, 1))
             for name, pts, q in zip(LOOKS, (per_terrain[:1], per_terrain[1:]), (quats[:1], quats[1:])) if pts}
    # every gait of a terrain's call met the same starts: do their falls lie on the same ones?
    out["shared_starts"] = {name: shared_starts(fails, [p.failures.shape[-1] for p in pts])
                            for name, (pts, fails, _) in looks.items()}
    frame = cfg.control.timestep * cfg.control.record_every
    out["near_falls"] = {name: near_falls(q, fails) for name, (_, fails, q) in looks.items()}
    out["how"] = {name: fall_axes(q, np.concatenate([p.fallen for p in pts], -1), frame)
                  for name, (pts, _, q) in looks.items()}
    # both groups' gaits in the order of the ``falls`` rows' gait index: postures and cycle length, so that a
    # fall's onset can be placed in its gait's cycle without simulating again
    lengths = [int(n) for g in best for n in g["length"]]
    out["gaits"] = {"postures": lengths, "cycle_s": cycle_seconds(lengths, cfg),
                    "walk_s": cfg.walk_steps * cfg.control.timestep}
    return out


def cycle_seconds(lengths, cfg) -> list[float]:
    """Each gait's cycle (all its postures once), in seconds, from its number of postures."""
    return [int(n) * int(posture_steps(int(n), cfg)) * cfg.control.timestep for n in lengths]


def fall_onsets(up, onset_deg: float = 30.0):
    """The onset frame of each fallen rollout: the first frame whose torso up vector ``up [falls, frames, 3]``
    tilts more than ``onset_deg`` from upright (a fallen rollout is inverted somewhere, so tilted there or
    before)."""
    return np.argmax(up[..., 2] < np.cos(np.radians(onset_deg)), -1)


def fall_axes(body_quat, fallen, frame: float, onset_deg: float = 30.0) -> dict:
    """How fallen rollouts went over. ``body_quat [..., frames, 4]`` (w, x, y, z) of the walk's recorded
    frames, ``fallen [...]``, ``frame`` seconds between frames. For each fallen rollout, at the first frame
    where the torso tilts more than ``onset_deg`` from upright (the onset): the torso's up vector in its own
    heading frame (heading = the torso's x axis projected on the ground, the walking direction) says
    ``backward`` (the nose rose: the top leans back), ``forward`` (nose down) or ``sideways`` (more roll
    than pitch). Returns the counts, the onset's time into the walk and the time from the onset to upside
    down (``[min, quartiles, max]`` in seconds), the median ``lean``: |lateral| / |fore-aft| component
    of the up vector at the onset, and ``falls``: per fallen rollout its index in ``fallen`` and its onset
    (seconds)."""
    f = np.asarray(fallen, bool)
    q = np.asarray(body_quat)[f]  # [falls, frames, 4]
    out = {"fallen": int(f.sum()), "backward": 0, "forward": 0, "sideways": 0}
    if not len(q):
        return out
    forward, up = (np.asarray(a, float) for a in torso_axes(q))  # the fitness's own axes
    inverted = up[..., 2] < 0.0
    i = np.arange(len(q))
    onset = fall_onsets(up, onset_deg)
    hx, hy = (forward[i, onset] / np.linalg.norm(forward[i, onset], axis=-1, keepdims=True)).T  # heading
    ux, uy = up[i, onset, 0], up[i, onset, 1]
    fore, lateral = hx * ux + hy * uy, hx * uy - hy * ux
    side = np.abs(lateral) > np.abs(fore)
    out.update(backward=int((~side & (fore < 0)).sum()), forward=int((~side & (fore >= 0)).sum()),
               sideways=int(side.sum()))
    quart = lambda v: np.percentile(v, [0, 25, 50, 75, 100]).round(3).tolist()
    out["onset_s"] = quart(onset * frame)
    # every fall: its index in ``fallen`` (gait, rollout) and its onset, seconds into the walk
    out["falls"] = [[*map(int, ix), round(float(t), 6)] for ix, t in zip(np.argwhere(f), onset * frame)]
    out["to_inverted_s"] = quart((np.argmax(inverted, -1) - onset) * frame)
    out["lean"] = float(np.median(np.abs(lateral) / np.maximum(np.abs(fore), 1e-9)))
    return out


def fall_cycles(how: dict, cycle_s) -> dict:
    """When the falls of one look began, from its ``fall_axes`` record (``how``, with its ``falls`` rows) and
    each gait's cycle length (``cycle_s``, seconds, by gait index): how many began in the walk's first second
    and in their gait's first cycle, and the count by cycle index (0 = the first cycle)."""
    rows = how.get("falls", [])  # [gait, (rollout,) onset]
    gait = np.array([r[0] for r in rows], int)
    onset = np.array([r[-1] for r in rows], float)
    index = np.floor(onset / np.asarray(cycle_s, float)[gait] + 1e-9).astype(int)
    return {"falls": len(rows), "first_second": int((onset < 1.0).sum()), "first_cycle": int((index == 0).sum()),
            "by_cycle": np.bincount(index).tolist() if len(rows) else []}


NEAR_FALL_DEG = (40.0, 50.0, 60.0)


def near_falls(body_quat, failed, thresholds=NEAR_FALL_DEG) -> dict:
    """Rollouts that tilted far and did not fail: ``body_quat [gaits, rollouts, frames, 4]`` (w, x, y, z),
    ``failed [gaits, rollouts]``. For each threshold (degrees from upright): ``share`` of all rollouts whose
    torso tilted past it in some frame and that did not fail, ``gaits`` with at least one such rollout, and
    ``rho`` / ``p``: Spearman of the per-gait near-fall share against the per-gait failure share (NaN where
    either is constant). Says whether falls are the tail of a tilt the search could see on every rollout."""
    _, up = torso_axes(np.asarray(body_quat))
    tilt = np.degrees(np.arccos(np.clip(np.asarray(up)[..., 2], -1.0, 1.0))).max(-1)  # [gaits, rollouts]
    failed = np.asarray(failed, bool)
    out = {}
    for th in thresholds:
        near = (tilt > th) & ~failed
        a, b = near.mean(-1), failed.mean(-1)
        rho, pv = spearmanr(a, b) if np.ptp(a) > 0 and np.ptp(b) > 0 else (np.nan, np.nan)
        out[f"{th:g}"] = {"share": float(near.mean()), "rollouts": int(near.sum()),
                          "gaits": int((near.sum(-1) > 0).sum()), "rho": float(rho), "p": float(pv)}
    return out


def shared_starts(fails, blocks=None, permutations: int = 10000, seed: int = 0) -> dict:
    """Whether gaits fall on the same starts: ``fails [gaits, rollouts]`` (every gait from the same starts),
    ``blocks`` the rollouts of each terrain in order (falls are moved only within their terrain).

    ``pairs``: pairs of gaits that fell on one start (the sum over starts of k (k - 1) / 2, k the gaits
    falling there). ``expected``: its mean if each gait's falls lay on starts of their own, each gait's
    falls placed at random over its terrain's starts (exact: the sum over gait pairs and terrains of
    n_g n_h / R); ``p``: the share of ``permutations`` such placements with as many pairs or more. A
    ``ratio`` far above 1 says the starts, not the gaits, make the falls. ``gaits_falling``: how many starts
    saw k gaits fall, for each k; ``worst``: the starts where most gaits fell, with that number."""
    f = np.asarray(fails, bool)
    g, r = f.shape
    blocks = [r] if blocks is None else list(blocks)
    if sum(blocks) != r:
        raise ValueError(f"blocks {blocks} add to {sum(blocks)} rollouts, fails has {r}")
    k = f.sum(0)
    pairs = int((k * (k - 1) // 2).sum())
    expected, rng, null = 0.0, np.random.default_rng(seed), np.zeros(permutations, np.int64)
    at = 0
    for size in blocks:
        n = f[:, at:at + size].sum(1).astype(float)
        expected += float((n.sum() ** 2 - (n ** 2).sum()) / 2 / size)
        for lo in range(0, permutations, 500):  # each gait's falls put on random starts of this terrain
            m = min(500, permutations - lo)
            ranks = rng.random((m, g, size)).argsort(-1).argsort(-1)
            kk = (ranks < n[None, :, None]).sum(1)  # [m, size]: gaits falling on each start
            null[lo:lo + m] += (kk * (kk - 1) // 2).sum(-1)
        at += size
    order = np.argsort(-k, kind="stable")[:5]
    return {"gaits": g, "rollouts": r, "failed": int(f.sum()), "pairs": pairs, "expected": expected,
            "ratio": pairs / expected if expected else float("nan"),
            "p": float((1 + (null >= pairs).sum()) / (1 + permutations)),
            "gaits_falling": {int(x): int((k == x).sum()) for x in np.unique(k)},
            "worst": [[int(i), int(k[i])] for i in order if k[i] > 0]}


def _per_gait(row: dict, look: str) -> tuple[np.ndarray, np.ndarray]:
    """(fall rate, mean fitness) of every gait of a row's look, groups in ``GROUPS`` order."""
    rates, means = [], []
    for group in GROUPS:
        s = row["groups"][group][look]
        rates.append(np.asarray(s["gait_failed"], float) / (s["rollouts"] / s["gaits"]))
        means.append(np.asarray(s["gait_means"], float))
    return np.concatenate(rates), np.concatenate(means)


def failed_score(row: dict) -> float:
    """What a failed rollout scored in a row's means: its ``worst`` (the run's ``fitness.worst``, unless
    ``--physics`` changed it), -2 for rows written before it was stored."""
    return float(row.get("worst", -2.0))


def falls_and_speed(row: dict, look: str) -> dict:
    """Are the gaits that fall the fast ones? Per gait of a row's look (both groups): the fall rate and the
    mean fitness of the rollouts that did not fail (``upright``: a failed rollout scores ``fitness.worst``,
    the row's ``worst``, -2 for rows written before it was stored). ``rho``, ``p``: their Spearman
    correlation; ``upright`` and ``mean`` (all rollouts) of the gaits that never fell and of those that did,
    with their numbers. A positive rho with a lower ``mean`` for the fallers says the falls come with speed
    but cost more than the speed gains: the objective prefers the gaits that do not fall, and only the
    search's few rollouts per evaluation miss them."""
    worst = failed_score(row)
    looks = [row["groups"][g][look] for g in GROUPS]
    fell = np.concatenate([s["gait_failed"] for s in looks]).astype(float)
    per = np.concatenate([np.full(s["gaits"], s["rollouts"] / s["gaits"]) for s in looks])  # rollouts a gait
    means = np.concatenate([s["gait_means"] for s in looks]).astype(float)
    rates = fell / per
    upright = np.where(fell < per, (means * per - worst * fell) / np.maximum(per - fell, 1), np.nan)
    ok, falling = rates == 0, (rates > 0) & np.isfinite(upright)
    rho = spearmanr(upright[np.isfinite(upright)], rates[np.isfinite(upright)]) if np.ptp(rates) else None
    return {"rho": float(rho.statistic) if rho else float("nan"), "p": float(rho.pvalue) if rho else float("nan"),
            "fall_free": int(ok.sum()), "falling": int(falling.sum()),
            "upright": [float(upright[ok].mean()) if ok.any() else float("nan"),
                        float(upright[falling].mean()) if falling.any() else float("nan")],
            "mean": [float(means[ok].mean()) if ok.any() else float("nan"),
                     float(means[falling].mean()) if falling.any() else float("nan")]}


def failing_gaits(rates, rollouts: int) -> tuple[np.ndarray, np.ndarray]:
    """``(q, dist)``: each gait's chance ``q[i]`` to fail at least once in ``rollouts`` rollouts, if it falls
    on a share ``rates[i]`` of its rollouts, each rollout on its own, and the Poisson-binomial distribution
    ``dist[k]`` of the number of gaits that fail."""
    q = 1.0 - (1.0 - np.asarray(rates, float)) ** rollouts
    dist = np.array([1.0])
    for x in q:
        dist = np.convolve(dist, [1.0 - x, x])
    return q, dist


def clean_check(rates, rollouts: int = 8) -> dict:
    """How often a check of ``rollouts`` rollouts a gait (the fidelity check: E on the other backend and E
    converged) sees none of the gaits fall, if gait i falls on a share ``rates[i]`` of its rollouts, each
    rollout on its own: the ``expected`` number of gaits failing in the check, the chance of a ``clean``
    check and of ``two_or_more`` failed gaits (the Poisson-binomial distribution of the failing gaits)."""
    q, dist = failing_gaits(rates, rollouts)
    return {"rollouts": int(rollouts), "expected": float(q.sum()), "clean": float(dist[0]),
            "two_or_more": float(dist[2:].sum())}


def copies_check(rates, copies: int, samples: int, looks: int = 2) -> dict:
    """What the fidelity check at ``copies`` starts a gait (``experiment.fidelity_copies``) should see: its
    ``looks`` (other backend, converged) of ``copies * samples`` rollouts a gait, counted as the check counts
    them, gait-looks with a failed rollout: the ``expected`` number, its 5-95% range (``low``, ``high``) and
    the chance of a ``clean`` check, and the fall rate a rollout may have for a clean check with a chance of
    0.9 (``rate_for_0.9``, the same for every gait)."""
    rates = np.asarray(rates, float)
    q, dist = failing_gaits(np.repeat(rates, looks), copies * samples)  # each look on its own
    cdf = np.cumsum(dist)
    return {"rollouts": int(copies * samples), "looks": looks, "gait_looks": looks * len(rates),
            "expected": float(q.sum()), "low": int(np.searchsorted(cdf, 0.05)),
            "high": int(np.searchsorted(cdf, 0.95)), "clean": float(dist[0]),
            "rate_for_0.9": float(-np.log(0.9) / (looks * len(rates) * copies * samples))}


def _drops(ref, re) -> dict:
    """Median and worst of the per-gait relative drops from ``ref`` to ``re`` (the fidelity check's measure)."""
    s = drop_stats(relative_drop(ref, re))
    return {"median": s["median_drop"], "worst": s["worst_drop"]}


def compare(base: dict, other: dict) -> dict:
    """``other`` against ``base`` per look both have: mean per-gait fall rate and fitness of each, the
    difference (other - base) and the exact paired Wilcoxon p of each, paired gait by gait; and the
    Spearman correlation of the per-gait fall rates (``fall_rate_rho``, with its p): for one run looked at
    from two sets of starts (``--key``), how far falling is a property of the gait.

    ``drop``: the fidelity check's relative drop (``evaluation.relative_drop``) per gait from ``base``'s mean
    to ``other``'s, median and worst: for one run's gaits on one key simulated by two backends or two
    physics (``--backend mjx``, ``--physics``), what the simulator changes, measured on every rollout of the
    look rather than on the fidelity check's few. ``reported_drop``: the same from the fitness the run
    reported for each gait to ``base``'s and to ``other``'s mean (the fidelity bars' measure, on this look's
    rollouts).

    ``worst``: the failed rollout's score in each row (``fitness.worst``, -2 where a row does not say). Where
    they differ, the fitness (not the fall rates) is on two scales: score both at one value (``--physics
    '{"fitness.worst": -2.0}'`` for the other run), as :func:`main` says."""
    out = {}
    worst = [failed_score(base), failed_score(other)]
    for look in LOOKS:
        if look not in base["groups"][GROUPS[0]] or look not in other["groups"][GROUPS[0]]:
            continue
        (ra, ma), (rb, mb) = _per_gait(base, look), _per_gait(other, look)
        if ra.shape != rb.shape:
            raise ValueError(f"{other['run']} has {rb.size} gaits, {base['run']} {ra.size}: they do not pair")
        rho = spearmanr(ra, rb) if np.ptp(ra) and np.ptp(rb) else None  # undefined where one side is constant
        out[look] = {"fall_rate": [float(ra.mean()), float(rb.mean())], "fall_rate_p": paired_test(rb, ra)["p_value"],
                     "fitness": [float(ma.mean()), float(mb.mean())], "fitness_diff": float(mb.mean() - ma.mean()),
                     "fitness_p": paired_test(mb, ma)["p_value"], "pairs": int(ra.size),
                     "fall_rate_rho": float(rho.statistic) if rho else float("nan"),
                     "fall_rate_rho_p": float(rho.pvalue) if rho else float("nan"), "worst": worst}
        rep = [np.concatenate([np.asarray(row["groups"][g]["reported_fitness"], float) for g in GROUPS])
               for row in (base, other)]
        if rep[0].shape == rep[1].shape == ma.shape and np.array_equal(rep[0], rep[1]):  # the same run's gaits
            out[look].update(drop=_drops(ma, mb), reported_drop=[_drops(rep[0], ma), _drops(rep[0], mb)])
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", type=Path, nargs="+", help="run folders, or JSON files written by --json")
    p.add_argument("--starts", type=int, default=16, help="fresh starts of E rollouts on the run's terrain (16)")
    p.add_argument("--terrains", type=int, default=2, help="unseen rough terrains, --starts rollouts each (2)")
    p.add_argument("--key", type=int, default=KEY, help=f"seed of the starts, the same for every run ({KEY})")
    p.add_argument("--backend", choices=("native", "mjx"), default="native",
                   help="simulator of every rollout (native: mujoco.rollout, the reference)")
    p.add_argument("--physics", type=json.loads, default=None, metavar="JSON",
                   help='config fields to simulate with instead of the run\'s, e.g. \'{"robot.kp": 6.0}\'')
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    if a.physics is not None and not isinstance(a.physics, dict):
        p.error(f"--physics={a.physics!r} is not allowed: a JSON object of config fields, e.g. '{{\"robot.kp\": 6.0}}'")
    if a.physics:
        try:
            override(mjx_hexapod.DEFAULT, a.physics)
        except ConfigError as err:  # an unknown field or a value out of its range
            p.error(f"--physics: {err}")
    if a.starts < 1:
        p.error(f"--starts={a.starts} is not allowed: 1 or more")
    if a.terrains < 0:
        p.error(f"--terrains={a.terrains} is not allowed: 0 or more")
    for r in a.runs:
        if r.suffix != ".json" and not (r / "results.json").exists():
            p.error(f"{r} has no results.json (a finished run folder, or a JSON written by --json, is needed)")
    rows = []
    for r in a.runs:
        t = time.time()
        kept = json.loads(r.read_text()) if r.suffix == ".json" else [score(r, a.starts, a.terrains, a.key, a.backend,
                                                                                    a.physics)]
        for row in kept:
            rows.append(row)
            how = f"read from {r}" if r.suffix == ".json" else f"{time.time() - t:.0f} s"
            print(f"{_label(row)} (optimised {row['aggregate_optimised']}, {row.get('backend', 'native')}, "
                  f"key {row['key']}, {how}):", flush=True)
            _print_row(row)
    for row in rows[1:]:
        print(f"{_label(row)} against {_label(rows[0])} (paired by seed and group, exact Wilcoxon):", flush=True)
        w0, w1 = failed_score(rows[0]), failed_score(row)
        if w0 != w1:
            print(f"  note: a failed rollout scores {w1:g} in {_label(row)} and {w0:g} in {_label(rows[0])}: the "
                  f"fitness below is on two scales (the fall rates are not); score both alike with --physics "
                  f"'{{\"fitness.worst\": {w0:g}}}'", flush=True)
        for look, c in compare(rows[0], row).items():
            print(f"  {look:15s} fall rate {100 * c['fall_rate'][0]:.2f}% -> {100 * c['fall_rate'][1]:.2f}% "
                  f"(p {c['fall_rate_p']:.3f})  fitness {c['fitness'][0]:.3f} -> {c['fitness'][1]:.3f} "
                  f"({c['fitness_diff']:+.3f}, p {c['fitness_p']:.3f})  per-gait fall rates correlated "
                  f"rho {c['fall_rate_rho']:.2f} (p {c['fall_rate_rho_p']:.1e})  [{c['pairs']} pairs]", flush=True)
            if "drop" in c:  # the same gaits, simulated again
                d, (r0, r1) = c["drop"], c["reported_drop"]
                print(f"  {look:15s} per-gait drop {100 * d['median']:.1f}% median / {100 * d['worst']:.1f}% worst; "
                      f"from the reported fitness {100 * r0['median']:.1f}% / {100 * r0['worst']:.1f}% -> "
                      f"{100 * r1['median']:.1f}% / {100 * r1['worst']:.1f}%", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


def _label(row: dict) -> str:
    """A row's run folder, with the backend and physics it was simulated with where not native and the run's own."""
    return (row["run"] + (f" [{row['backend']}]" if row.get("backend", "native") != "native" else "")
            + (f" {row['physics']}" if row.get("physics") else ""))


def _print_row(row: dict) -> None:
    """The per-group lines of one run."""
    for group, g in row["groups"].items():
        for name in LOOKS:
            if name in g:
                s = g[name]
                causes = ", ".join(f"{c} {n}" for c, n in s["causes"].items() if n)
                print(f"  {group:16s} {name:15s} mean {s['mean_fitness']:.3f}  failed {s['failed']} of "
                      f"{s['rollouts']} ({100 * s['failed'] / s['rollouts']:.1f}%)  gaits with a fall "
                      f"{s['gaits_with_a_fall']} of {s['gaits']}  [{causes or 'none'}]", flush=True)
    for name in LOOKS:
        if name in row["groups"][GROUPS[0]]:
            f = falls_and_speed(row, name)
            print(f"  both groups      {name:15s} falls and speed: upright mean of the {f['fall_free']} gaits that "
                  f"never fell {f['upright'][0]:.3f}, of the {f['falling']} that fell {f['upright'][1]:.3f} (Spearman "
                  f"of upright mean and fall rate {f['rho']:+.2f}, p {f['p']:.3g}); mean with the falls "
                  f"{f['mean'][0]:.3f} against {f['mean'][1]:.3f}", flush=True)
            c = clean_check(_per_gait(row, name)[0], 2 * int(row.get("samples", 4)))
            print(f"  both groups      {name:15s} a fidelity check of {c['rollouts']} rollouts a gait at these fall "
                  f"rates: {c['expected']:.2f} failed gaits expected, none with a chance of {c['clean']:.2f}, two or "
                  f"more {c['two_or_more']:.2f}", flush=True)
            copies = DEFAULT.experiment.fidelity_copies
            c = copies_check(_per_gait(row, name)[0], copies, int(row.get("samples", 4)))
            print(f"  both groups      {name:15s} the fidelity check at {copies} starts a gait ({c['looks']} looks of "
                  f"{c['rollouts']} rollouts a gait): {c['expected']:.1f} of {c['gait_looks']} gait-looks with a "
                  f"fall expected (5-95%: {c['low']}-{c['high']}), none with a chance of {c['clean']:.1e}; a chance "
                  f"of 0.9 needs a fall rate of {100 * c['rate_for_0.9']:.4f}% or less", flush=True)
    for name, s in row.get("shared_starts", {}).items():
        print(f"  both groups      {name:15s} {s['failed']} falls of {s['gaits']} gaits on {s['rollouts']} shared "
              f"starts: {s['pairs']} pairs of gaits fell on the same start, {s['expected']:.1f} expected if each "
              f"gait fell on starts of its own (x{s['ratio']:.2f}, p {s['p']:.4f}); starts by gaits falling "
              f"{s['gaits_falling']}", flush=True)
    for name, nf in row.get("near_falls", {}).items():
        print(f"  both groups      {name:15s} near falls (tilted past, did not fail): " + ", ".join(
            f"{th} deg {100 * v['share']:.2f}% of rollouts, {v['gaits']} gaits (Spearman with the fall rate "
            f"{v['rho']:+.2f})" for th, v in nf.items()), flush=True)
    for name, h in row.get("how", {}).items():
        if h["fallen"]:
            print(f"  both groups      {name:15s} how they fell: backward {h['backward']}, forward {h['forward']}, "
                  f"sideways {h['sideways']} of {h['fallen']}; tilt past 30 deg at {h['onset_s'][2]:.2f} s into the "
                  f"walk (median; {h['onset_s'][0]:.2f}-{h['onset_s'][4]:.2f}), upside down "
                  f"{h['to_inverted_s'][2]:.2f} s later (median; {h['to_inverted_s'][0]:.2f}-{h['to_inverted_s'][4]:.2f})",
                  flush=True)
            if "falls" in h and "gaits" in row:  # files written before the per-fall rows lack them
                c = fall_cycles(h, row["gaits"]["cycle_s"])
                print(f"  both groups      {name:15s} when they fell: {c['first_second']} of {c['falls']} began in the "
                      f"walk's first second, {c['first_cycle']} in their gait's first cycle; by cycle "
                      f"{c['by_cycle']}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
