"""Videos replay the scored rollout; a machine without EGL still runs and says why no video was written; figures."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

import mjx_hexapod as mh
from mjx_hexapod import evaluation, pipeline, render, robot, viz, writers
from mjx_hexapod.store import RunFolderError, RunStore
from mjx_hexapod.task import HexapodTask

ROOT = Path(__file__).resolve().parents[1]

# A sitecustomize that makes every EGL and OSMesa library unloadable, as on a GPU server without them.
NO_GL = textwrap.dedent('''
    import ctypes
    _init = ctypes.CDLL.__init__
    def _refuse(self, name, *args, **kwargs):
        if name and any(s in str(name) for s in ("EGL", "OSMesa", "libGL")):
            raise OSError(f"simulated: {name}: cannot open shared object file")
        _init(self, name, *args, **kwargs)
    ctypes.CDLL.__init__ = _refuse
''')


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # imageio-ffmpeg reads the clip back in this process
def test_video_shows_the_scored_rollout(tmp_path, short_config):
    """The video shows the unperturbed start (the one rollout of ``samples=1``), and the renderer replays
    exactly the recorded states: its torso path equals the scored one to 1 mm."""
    task = HexapodTask("rough", 0, short_config, "native")
    roll = evaluation.video_rollout(task, mh.tripod_gait(short_config))
    scored = task.evaluate(jax.tree.map(lambda x: x[None], mh.tripod_gait(short_config)), samples=1)
    assert roll.fitness == pytest.approx(float(scored.total[0]), abs=1e-6) and not roll.failed
    fps = 1.0 / (short_config.control.record_every * short_config.control.timestep)
    r = render.render_video(robot.mjcf("rough", 0, short_config), roll.qpos, tmp_path / "clip.mp4", fps,
                            width=160, height=120)
    assert r["path"] is not None, r["reason"]
    assert np.abs(r["replayed_body_pos"] - roll.body_pos).max() < 1e-3
    frames = render.read_frames(tmp_path / "clip.mp4")
    assert frames.shape[1:] == (120, 160, 3) and len(frames) == len(roll.qpos)
    assert frames.std() > 10  # not a blank or single-colour image
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5  # the robot moved


def test_the_videos_show_the_run_s_best_gaits():
    """The gaits a run's videos show: the source gait of the highest reported fitness, the target gait of the
    highest over both conditions, named by its condition; ``every``: each gait of each final group."""
    g = lambda *f: ("target", None, np.asarray(f))
    groups = {"source": ("source", None, np.asarray([1.0, 3.0, 2.0])), "target_transfer": g(2.0, 2.5, 1.0),
              "target_scratch": g(2.7, 0.5, 2.6), "initial_transfer": g(9.0, 9.0, 9.0)}
    assert evaluation.video_choice(groups) == [("source", "source", 1), ("target_scratch", "target_scratch", 0)]
    groups["target_transfer"] = g(2.0, 2.8, 1.0)
    assert evaluation.video_choice(groups)[1] == ("target_transfer", "target_transfer", 1)
    assert evaluation.video_choice({"source": groups["source"]}) == [("source", "source", 1)]
    every = evaluation.video_choice(groups, every=True)
    assert [n for n, _, _ in every] == [f"{grp}_seed{i}" for grp in ("source", "target_transfer", "target_scratch")
                                       for i in range(3)]
    assert all(n == f"{grp}_seed{i}" for n, grp, i in every)


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # imageio-ffmpeg reads the clip back in this process
def test_videos_of_a_run_made_without_them(smoke_run, tmp_path):
    """``experiments/video.py RUN`` (``writers.videos_of_run``) on a run made with ``experiment.video`` false:
    the best source and target gaits' videos, each the unperturbed rollout that the native task scores (the
    fitness of ``samples=1``), replayed to 1 mm, with the reported fitness beside it; the run folder is not
    written, and a second call into the same folder refuses before writing anything."""
    out = smoke_run[0]
    before = sorted(p.name for p in out.iterdir())
    groups = evaluation.results_groups(json.loads((out / "results.json").read_text()))
    record = writers.videos_of_run(out, tmp_path / "videos")
    assert sorted(p.name for p in out.iterdir()) == before
    chosen = evaluation.video_choice(groups)
    assert list(record["videos"]) == [n for n, _, _ in chosen] and len(chosen) == 2
    exp = pipeline.Experiment(RunStore.open(out), "native", progress=False)
    for name, group, i in chosen:
        v = record["videos"][name]
        task_name, gaits, fit = groups[group]
        scored = exp.task(task_name, backend="native").evaluate(jax.tree.map(lambda x: x[i:i + 1], gaits), samples=1)
        assert v["seed"] == i and v["fitness"] == pytest.approx(float(np.asarray(fit)[i]))
        assert v["video_fitness"] == pytest.approx(float(scored.total[0]), abs=1e-6)
        assert v["failed"] == bool(sum(v["causes"].values()))
        assert v["path"] is not None, v.get("reason")
        assert Path(v["path"]).exists() and v["replay_error_m"] < 1e-3
    assert json.loads((tmp_path / "videos" / "videos.json").read_text())["videos"] == record["videos"]
    kept = sorted((tmp_path / "videos").iterdir())
    with pytest.raises(RunFolderError, match="exists"):
        writers.videos_of_run(out, tmp_path / "videos")
    assert sorted((tmp_path / "videos").iterdir()) == kept
    with pytest.raises(RunFolderError, match="no results.json"):
        writers.videos_of_run(tmp_path / "videos", tmp_path / "other")


def test_without_egl_the_package_runs_and_says_why_no_video(tmp_path):
    """experiments/source.py on a machine without libEGL (simulated): it runs, writes its per-run curves and
    figures, and says why there is no video."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(NO_GL)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT), os.environ.get("PYTHONPATH", "")]),
               MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "source.py"), "--preset", "smoke", "--backend",
                        "native", "--no-progress", "--seeds", "3", "--source-trials", "1", "--generations", "2",
                        "--experiment.video", "true", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    r = json.loads((out / "results.json").read_text())
    video = r["videos"]["source"]
    assert video["path"] is None and "no OpenGL backend worked" in video["reason"]
    assert "egl" in video["reason"] and "osmesa" in video["reason"]
    assert "video skipped" in p.stdout + p.stderr
    assert not list(out.glob("*.mp4"))
    assert np.shape(r["source"]["best"]) == (3, 3) and np.shape(r["source"]["mean"]) == (3, 3)  # per run
    counts = np.asarray(r["source"]["posture_counts"])
    assert counts.shape == (3, 3, 4) and np.all(counts.sum(-1) == 20)
    assert len(r["evaluations"]) == 3 and r["config"]["mgg"]["population"] == 20
    assert (out / "fig10_source_fitness.png").exists() and (out / "fig11_posture_counts.png").exists()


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
        "f14": viz.transfer_figure(curves, curves - 1, curves - 0.5, curves - 1.5, evaluations=np.arange(11) * 10),
    }.items():
        fig.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 5000


def test_motion_vector_figure_keeps_every_arrow_inside():
    m = np.array([[0.12, 0.2, -0.1], [0.12, -0.2, -0.1], [0, 0.25, -0.1], [0, -0.25, -0.1], [-0.12, 0.2, -0.1],
                  [-0.12, -0.2, -0.1]])
    v = np.tile([-0.3, 0.05, 0.0], (6, 1))  # long strokes that reach past the feet
    fig = viz.motion_vector_figure(m, v, np.linspace(0, 0.9, 6))
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ends = np.concatenate([m[:, :2] - v[:, :2] / 2, m[:, :2] + v[:, :2] / 2])
    assert np.all(ends[:, 0] > x0) and np.all(ends[:, 0] < x1) and np.all(ends[:, 1] > y0) and np.all(ends[:, 1] < y1)
    # labels sit outward of their foot: above for left legs, below for right legs
    texts = [t for t in ax.texts if t.get_text().startswith("leg")]
    assert [t.get_va() for t in texts] == ["bottom", "top"] * 3


def test_landscape_marks_failed_cells_apart():
    xs, ys = np.linspace(0, 1, 5), np.linspace(0, 1, 4)
    rec = {k: np.ones((5, 4)) for k in ("total", "heading", "posture", "distance")}
    failed = np.zeros((5, 4), bool)
    failed[0, 0] = failed[4, 3] = True
    rec["failed"], rec["cause"] = failed, np.where(failed, "fallen", "")
    fig = viz.landscape_figure(xs, ys, rec, "x", "y")
    img = fig.axes[0].images[0].get_array()
    assert np.ma.is_masked(img) and img.mask.sum() == 2  # failed cells are out of the colour scale
    assert any("failed rollout (2 cells: fallen 2)" in t.get_text() for t in fig.legends[0].get_texts())
