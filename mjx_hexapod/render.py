"""Headless video of a recorded rollout, rendered in a separate process with a GL backend that works.

MuJoCo chooses its OpenGL backend once, when ``mujoco`` is first imported
(``MUJOCO_GL``), and a backend whose system library is missing (EGL on a GPU
server without libEGL) breaks that import. So nothing here touches GL in the
calling process: :func:`render_video` writes the model and the recorded
states to a file and starts ``python -m mjx_hexapod.render`` (spawned, not
forked) with ``MUJOCO_GL`` set to each backend in turn (the user's own
choice first, then ``egl``, then ``osmesa``). The first that renders wins;
if none does, the video is skipped with a one-line reason.

The child replays exactly the recorded states (``qpos`` every
``record_every`` physics steps of the scored rollout): it sets them,
calls ``mj_forward`` and renders, and reports the torso path it replayed,
which the caller compares with the scored trajectory.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

BACKENDS = ("egl", "osmesa")


def backends_to_try() -> list[str]:
    """The user's ``MUJOCO_GL`` first (or the one :mod:`mjx_hexapod._gl` set aside), then egl, osmesa."""
    user = os.environ.get("MJX_HEXAPOD_GL") or os.environ.get("MUJOCO_GL", "").lower()
    if user in ("disable", "disabled", "off", "false", "0"):
        return []
    order = [user] if user else []
    return order + [b for b in BACKENDS if b not in order]


def render_video(xml: str, qpos: np.ndarray, path, fps: float, width: int = 320, height: int = 240,
                 camera: str = "track", timeout: float = 600) -> dict:
    """Render ``qpos[T, nq]`` of the model ``xml`` to ``path`` (MP4, or GIF by suffix).

    Returns ``{"path": str | None, "gl": backend | None, "replayed_body_pos": [T, 3] | None, "reason": str}``.
    """
    tried = []
    with tempfile.TemporaryDirectory(prefix="mjx_hexapod_render_") as tmp:
        job = Path(tmp) / "job.npz"
        done = Path(tmp) / "done.npz"
        np.savez(job, xml=np.asarray(xml), qpos=np.asarray(qpos, np.float64), fps=fps, width=width, height=height,
                 camera=np.asarray(camera), out=np.asarray(str(path)), done=np.asarray(str(done)))
        if not backends_to_try():
            return {"path": None, "gl": None, "replayed_body_pos": None,
                    "reason": "video skipped: MUJOCO_GL=disable"}
        for backend in backends_to_try():
            env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend, MJX_HEXAPOD_PIN_XLA="0")
            env.pop("MJX_HEXAPOD_GL", None)
            # close_fds=False lets Python spawn the child (posix_spawn) instead of forking a process that runs JAX
            p = subprocess.run([sys.executable, "-m", "mjx_hexapod.render", str(job)], env=env, capture_output=True,
                               text=True, timeout=timeout, close_fds=False)
            if p.returncode == 0 and done.exists():
                out = np.load(done)
                return {"path": str(path), "gl": backend, "replayed_body_pos": out["body_pos"], "reason": ""}
            last = (p.stderr.strip().splitlines() or ["no output"])[-1]
            tried.append(f"{backend}: {last[:160]}")
    return {"path": None, "gl": None, "replayed_body_pos": None,
            "reason": "video skipped: no OpenGL backend worked (" + "; ".join(tried) + "); on Debian/Ubuntu "
                      "`apt-get install libegl1 libegl-mesa0` (EGL) or `libosmesa6` (OSMesa)"}


def _child(job_path: str) -> int:
    """The rendering process: replay the states, write the video and the replayed torso path."""
    job = np.load(job_path)
    import mujoco
    import imageio.v2 as imageio

    from mjx_hexapod import constants

    model = mujoco.MjModel.from_xml_string(str(job["xml"]))
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, int(job["width"]))
    model.vis.global_.offheight = max(model.vis.global_.offheight, int(job["height"]))
    data = mujoco.MjData(model)
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, constants.TORSO)
    frames, path = [], []
    with mujoco.Renderer(model, int(job["height"]), int(job["width"])) as renderer:
        for q in job["qpos"]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            path.append(data.xpos[torso].copy())
            renderer.update_scene(data, camera=str(job["camera"]))
            frames.append(renderer.render().copy())
    out = str(job["out"])
    fps = float(job["fps"])
    if out.endswith(".gif"):
        imageio.mimsave(out, frames, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(out, frames, fps=fps, macro_block_size=8)
    np.savez(str(job["done"]), body_pos=np.asarray(path))
    return 0


def read_frames(path) -> np.ndarray:
    """Frames ``[T, H, W, 3]`` of a written video."""
    import imageio.v2 as imageio

    return np.stack(list(imageio.mimread(str(path), memtest=False))) if str(path).endswith(".gif") else \
        np.stack([f for f in imageio.get_reader(str(path))])


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1]))
