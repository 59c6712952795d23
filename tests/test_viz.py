"""Headless video frames and the paper's figures."""

import numpy as np

import mjx_hexapod as mh
from mjx_hexapod import viz


def test_render_frames_are_not_blank(tmp_path, short_config):
    frames = viz.render_gait(mh.tripod_gait(short_config), "rough", 0, short_config, seconds=0.3, fps=10,
                             width=160, height=120)
    assert frames.shape[1:] == (120, 160, 3) and frames.shape[0] >= 3
    assert frames.std() > 10  # not a blank or single-colour image
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5  # the robot moved
    path = viz.write_video(frames, tmp_path / "clip.gif", fps=10)
    assert (tmp_path / "clip.gif").stat().st_size > 1000 and path.endswith(".gif")


def test_figures_draw(tmp_path):
    rng = np.random.default_rng(0)
    curves = np.cumsum(rng.random((3, 11)), 1)
    counts = rng.integers(0, 6, (3, 11, 4))
    paths = rng.normal(size=(12, 6, 3))
    for name, fig in {
        "f10": viz.fitness_figure(curves, curves - 1),
        "f11": viz.posture_count_figure(counts),
        "f12": viz.foot_path_figure(paths),
        "f13": viz.motion_vector_figure(paths[0], paths[1] * 0.1, np.linspace(0, 1, 6)),
        "f14": viz.transfer_figure(curves, curves - 1, curves - 0.5, curves - 1.5),
    }.items():
        fig.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
