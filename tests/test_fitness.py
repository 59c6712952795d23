"""Eq. (2) and (3) on hand-built trajectories, failure causes on hand-made rollouts, robust aggregation."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod.config import override
from mjx_hexapod.fitness import CAUSES, aggregate, fitness
from mjx_hexapod.rollout import Trajectory

CFG = mh.DEFAULT
LAUNCH = 0.3  # launch height used with these trajectories [m]


def traj(displacement, yaw=0.0, frames=5, nan=False, flip=False, vmax=1.0, start_yaw=0.0, zmax=0.17, vz=0.1,
         start=(0.0, 0.0)):
    t = np.linspace(0, 1, frames)[:, None]
    pos = np.zeros((frames, 3))
    pos[:, :2] = np.asarray(start) + t * np.asarray(displacement, float)
    pos[:, 2] = 0.17
    quat = np.tile([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], (frames, 1))
    if flip:
        quat[-1] = [0, 1, 0, 0]  # 180 deg about x: upside down
    if nan:
        pos[2, 0] = np.nan
    f32 = lambda x: np.asarray([x], np.float32)
    return Trajectory(pos[None].astype(np.float32), quat[None].astype(np.float32),
                      np.zeros((1, frames, 6, 3), np.float32), f32(vmax), f32(zmax), f32(vz), np.array([False]),
                      f32(start_yaw))


def fit(t, config=CFG, area=np.inf):
    return fitness(t, config, area, LAUNCH)


def test_straight_walk_scores_eq2_by_hand():
    f = fit(traj([1.0, 0.0]))
    # f_a = exp(0) = 1, f_q = 1, f_d = 1 m: f = 1 + 1 + 2
    np.testing.assert_allclose([f.total[0], f.heading[0], f.posture[0], f.distance[0]], [4.0, 1.0, 1.0, 2.0], atol=1e-6)
    assert f.failures[0] == 0


def test_diagonal_walk_and_sideways_heading():
    d = 0.5 * np.array([1.0, 1.0]) / np.sqrt(2)
    f = fit(traj(d, yaw=np.pi / 4))
    np.testing.assert_allclose(f.heading[0], np.exp(-(np.pi / 4) ** 2), rtol=1e-5)
    np.testing.assert_allclose(f.posture[0], 1.0, atol=1e-6)  # body faces where it goes
    f2 = fit(traj([0.5, 0.0], yaw=np.pi / 2))
    np.testing.assert_allclose(f2.posture[0], 0.0, atol=1e-6)  # walks sideways
    f3 = fit(traj([-0.5, 0.0], yaw=0.0))
    np.testing.assert_allclose(f3.posture[0], -1.0, atol=1e-6)  # walks backwards
    np.testing.assert_allclose(f3.heading[0], np.exp(-np.pi**2), rtol=1e-4)


def test_direction_is_measured_from_the_start_heading():
    """A robot started 30 deg to the left that walks straight along its own heading scores like a straight walk."""
    a = np.deg2rad(30)
    f = fit(traj([np.cos(a), np.sin(a)], yaw=a, start_yaw=a))
    np.testing.assert_allclose([f.total[0], f.heading[0]], [4.0, 1.0], atol=1e-5)
    g = fit(traj([1.0, 0.0], yaw=0.0, start_yaw=a))  # walked along world x: 30 deg off its own straight line
    np.testing.assert_allclose(g.heading[0], np.exp(-a**2), rtol=1e-5)


@pytest.mark.parametrize("kw,cause", [
    ({"nan": True}, "diverged"),
    ({"vmax": 1e4}, "diverged"),
    ({"zmax": LAUNCH + 0.01}, "launched"),
    ({"vz": CFG.fitness.launch_speed + 0.1}, "launched"),
    ({"flip": True}, "fallen"),
    ({"start": (1.45, 0.0), "displacement": [0.1, 0.0]}, "left_area"),
])
def test_failure_causes_on_hand_made_rollouts(kw, cause):
    args = {"displacement": [0.3, 0.0], **kw}
    f = fit(traj(**args), area=1.5)
    assert f.total[0] == CFG.fitness.worst
    assert {c: int(getattr(f, c)[0]) for c in CAUSES} == {c: int(c == cause) for c in CAUSES}
    assert np.isfinite(f.heading[0]) and np.isfinite(f.distance[0]) and f.heading[0] == 0


def test_first_cause_wins():
    f = fit(traj([0.3, 0.0], flip=True, zmax=1.0, nan=True))
    assert (int(f.diverged[0]), int(f.launched[0]), int(f.fallen[0])) == (1, 0, 0)
    g = fit(traj([0.3, 0.0], flip=True, zmax=1.0))
    assert (int(g.launched[0]), int(g.fallen[0])) == (1, 0)


def test_a_near_fall_counts_as_a_fall_only_past_fall_tilt_deg():
    """A torso that pitches 70 deg and comes back is upright at the default (a fall is upside down) and fallen
    with fitness.fall_tilt_deg 60; at 80 it is not; upside down is fallen at every setting."""
    t = traj([0.3, 0.0], frames=5)
    a = np.radians(70.0)
    t.body_quat[0, 2] = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]  # frame 2: 70 deg about y
    at = lambda deg: override(CFG, {"fitness.fall_tilt_deg": deg})
    assert fit(t).failures[0] == 0 and fit(t, at(80.0)).failures[0] == 0
    f = fit(t, at(60.0))
    assert (int(f.fallen[0]), float(f.total[0])) == (1, CFG.fitness.worst)
    for deg in (90.0, 60.0, 30.0):
        assert int(fit(traj([0.3, 0.0], flip=True), at(deg)).fallen[0]) == 1
    with pytest.raises(mh.ConfigError, match="fitness.fall_tilt_deg"):
        at(120.0)


def test_a_fast_walk_is_not_a_failure_unless_capped():
    fast = traj([5.0, 0.0])  # 5 m in the episode: well above 0.35 m/s
    assert fit(fast).failures[0] == 0
    capped = override(CFG, {"fitness.max_speed": 0.35})
    assert fit(fast, capped).diverged[0] == 1


def test_valid_fitness_is_above_the_bound_and_worst_below_it():
    """f = eta_a f_a + eta_q f_q + eta_d f_d >= -eta_q (f_a, f_d >= 0, f_q >= -1), and it reaches near that bound."""
    rng = np.random.default_rng(0)
    vals = []
    for _ in range(50):
        d = rng.normal(size=2) * 0.02
        vals.append(float(fit(traj(d, yaw=np.arctan2(d[1], d[0]) + np.pi)).total[0]))  # walking backwards
    assert min(vals) >= -CFG.fitness.eta_q - 1e-6
    assert min(vals) < -0.9  # the bound is tight, not loose
    assert CFG.fitness.worst < -CFG.fitness.eta_q


def test_aggregate_mean_quantile_and_cause_counts():
    totals = np.array([[4.0, 2.0, -2.0, 3.0]], np.float32)
    z = np.zeros((1, 4), np.int32)
    fallen = np.array([[0, 0, 1, 0]], np.int32)
    per = mh.Fitness(jnp.asarray(totals), jnp.asarray(totals / 4), jnp.asarray(totals / 4), jnp.asarray(totals / 2),
                     z, z, jnp.asarray(fallen), z)
    m = aggregate(per, CFG)
    np.testing.assert_allclose(m.total, [1.75])  # the failed sample counts as worst
    np.testing.assert_allclose(m.distance, [(2.0 + 1.0 + 1.5) / 3])  # terms: mean over samples that did not fail
    assert int(m.fallen[0]) == 1 and int(m.failures[0]) == 1 and bool(m.failed[0])
    q = aggregate(per, override(CFG, {"fitness.aggregate": "quantile", "fitness.quantile": 0.25}))
    np.testing.assert_allclose(q.total, [np.quantile(totals, 0.25)])
