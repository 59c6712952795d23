"""Videos of a finished run's best gaits, for runs made without them (``--experiment.video false``, as the
GPU runs are), or of every best gait.

    python experiments/video.py runs/paper-gpu                  # the best source and best target gait
    python experiments/video.py runs/paper-gpu --every --out runs/paper-gpu-videos

Each gait's unperturbed rollout is simulated on native MuJoCo at the run's config and rendered from its
recorded states, as a run's own videos are: the video shows the rollout that is scored. Writes the videos
and ``videos.json`` into ``--out`` (default ``RUN_DIR/videos``), never over a file already there, and
prints for each gait its reported fitness, the video rollout's fitness, whether it failed (and why) and
how far the replayed torso path is from the scored one. Rendering needs an OpenGL backend (EGL or OSMesa;
``MUJOCO_GL``); without one the rollouts are still scored and the reason is printed.
"""

import argparse
import sys
from pathlib import Path

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod.store import RunFolderError
from mjx_hexapod.writers import videos_of_run


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, default=None, help="folder of the videos (default RUN_DIR/videos)")
    p.add_argument("--every", action="store_true", help="every best gait (each seed of each group), not the "
                                                        "two a run's own videos show")
    a = p.parse_args()
    try:
        record = videos_of_run(a.run_dir, a.out, a.every)
    except RunFolderError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print("| gait | seed | reported fitness | video fitness | failed | replay error | file |")
    print("|---|---:|---:|---:|---|---:|---|")
    for name, v in record["videos"].items():
        causes = ", ".join(c for c, n in v["causes"].items() if n) or "-"
        err = f"{1000 * v['replay_error_m']:.3f} mm" if "replay_error_m" in v else "-"
        print(f"| {name} | {v['seed']} | {v['fitness']:.3f} | {v['video_fitness']:.3f} | "
              f"{'yes (' + causes + ')' if v['failed'] else 'no'} | {err} | {v['path'] or v.get('reason', '')} |")
    failed = sum(v["failed"] for v in record["videos"].values())
    print(f"{failed} of {len(record['videos'])} videos show a failed rollout")
    return 0


if __name__ == "__main__":
    sys.exit(main())
