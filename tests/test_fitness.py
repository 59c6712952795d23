import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod.fitness import fitness
from mjx_hexapod.rollout import Trajectory

CFG = mh.DEFAULT


def traj(displacement, yaw=0.0, frames=5, nan=False, flip=False, vmax=1.0):
    t = np.linspace(0, 1, frames)[:, None]
    pos = np.zeros((frames, 3))
    pos[:, :2] = t * np.asarray(displacement, float)
    pos[:, 2] = 0.17
    quat = np.tile([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], (frames, 1))
    if flip:
        quat[-1] = [0, 1, 0, 0]  # 180 deg about x: upside down
    if nan:
        pos[2, 0] = np.nan
    return Trajectory(pos[None].astype(np.float32), quat[None].astype(np.float32),
                      np.zeros((1, frames, 6, 3), np.float32), np.array([vmax], np.float32), np.array([False]))


def test_straight_walk_scores_eq2_by_hand():
    f = fitness(traj([1.0, 0.0]), CFG)
    # f_a = exp(0) = 1, f_q = 1, f_d = 1 m: f = 1 + 1 + 2
    np.testing.assert_allclose([f.total[0], f.heading[0], f.posture[0], f.distance[0]], [4.0, 1.0, 1.0, 2.0], atol=1e-6)


def test_diagonal_walk_and_sideways_heading():
    d = 0.5 * np.array([1.0, 1.0]) / np.sqrt(2)
    f = fitness(traj(d, yaw=np.pi / 4), CFG)
    np.testing.assert_allclose(f.heading[0], np.exp(-(np.pi / 4) ** 2), rtol=1e-5)
    np.testing.assert_allclose(f.posture[0], 1.0, atol=1e-6)  # body faces where it goes
    f2 = fitness(traj([0.5, 0.0], yaw=np.pi / 2), CFG)
    np.testing.assert_allclose(f2.posture[0], 0.0, atol=1e-6)  # walks sideways
    f3 = fitness(traj([-0.5, 0.0], yaw=0.0), CFG)
    np.testing.assert_allclose(f3.posture[0], -1.0, atol=1e-6)  # walks backwards
    np.testing.assert_allclose(f3.heading[0], np.exp(-np.pi**2), rtol=1e-4)


@pytest.mark.parametrize("kw", [{"nan": True}, {"flip": True}, {"vmax": 1e4}, {"displacement": [5.0, 0.0]}])
def test_failed_rollouts_get_the_worst_value(kw):
    args = {"displacement": [0.3, 0.0], **kw}
    f = fitness(traj(**args), CFG)
    assert f.total[0] == CFG.fitness.worst
    assert f.failed[0]
    assert np.isfinite(f.heading[0]) and np.isfinite(f.distance[0])


def test_worst_is_below_every_valid_fitness():
    rng = np.random.default_rng(0)
    for _ in range(50):
        f = fitness(traj(rng.normal(size=2) * 0.3, yaw=rng.uniform(-3, 3)), CFG)
        assert f.total[0] > CFG.fitness.worst
