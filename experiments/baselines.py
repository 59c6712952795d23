"""MGG against evosax strategies at equal evaluations, on the source (flat) and target (rough) tasks.

    python experiments/baselines.py --preset quick --out runs/baselines             # CPU, minutes
    python experiments/baselines.py --preset study --seeds 5 --out runs/baselines   # a GPU: the paper's budget
    python experiments/baselines.py --merge runs/b-source runs/b-target --out runs/b   # one table from two calls

Every method: the same HexapodTask, fitness, runs (seeds x source trials) and
evaluations per run (MGG's: population + generations x families x offspring).
The evosax strategies (CMA_ES, SimpleGA, Open_ES by default) search a fixed
3-posture genome (54 numbers in [0, 1] mapped to Table I); MGG searches
from scratch (no transfer) on both tasks. Writes baselines.json, a Markdown
table (baselines.md) and a figure of best fitness against evaluations with
95% bands (baselines.png). Needs the optional extra: pip install -e ".[baselines]".
--merge joins the folders of separate calls of the same comparison (each
with its own --tasks) into one new folder, without simulating anything.
"""

import json
import sys
from pathlib import Path

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod import baselines, cli
from mjx_hexapod.config import ConfigError
from mjx_hexapod.task import resolve_mjx_impl
from mjx_hexapod.store import RunFolderError, check_new_folder


def main(argv=None) -> int:
    parser = cli.build_parser(__doc__, preset_default="quick")
    parser.add_argument("--strategies", nargs="+", default=list(baselines.STRATEGIES))
    parser.add_argument("--tasks", nargs="+", default=["source", "target"], choices=["source", "target"])
    parser.add_argument("--postures", type=int, default=3, help="postures of the fixed-length genome (3..6)")
    parser.add_argument("--merge", type=Path, nargs="+", default=None, metavar="FOLDER",
                        help="join the baselines.json of these folders (same comparison, other tasks) into --out")
    args = parser.parse_args(argv)
    if args.merge:
        return merge(args.merge, Path(args.out) if args.out else None)
    try:
        # control.mjx_impl "auto" (the study preset's) as a run resolves it: the saved config names what ran
        config = resolve_mjx_impl(cli.config_from_args(args))
        out = Path(args.out) if args.out else Path("runs") / "baselines"
        check_new_folder(out)
    except (ConfigError, RunFolderError) as err:
        cli.fail(str(err))
    try:
        import evosax  # noqa: F401
    except ImportError:
        cli.fail('experiments/baselines.py needs evosax: pip install -e ".[baselines]"')
    out.mkdir(parents=True, exist_ok=True)
    def partial(res):  # what is finished so far, in case the run is stopped
        (out / "baselines.partial.json").write_text(json.dumps({**res, "config": config.to_dict()}))

    res = baselines.compare(config, args.strategies, args.tasks, config.experiment.backend, args.postures,
                            log=lambda m: print(m, flush=True), partial=partial)
    res["config"] = config.to_dict()
    write(out, res)
    (out / "baselines.partial.json").unlink(missing_ok=True)
    return 0


def write(out: Path, res: dict) -> None:
    (out / "baselines.json").write_text(json.dumps(res))
    (out / "baselines.md").write_text(baselines.table(res) + "\n")
    fig = baselines.figure(res)
    fig.savefig(out / "baselines.png", dpi=110)
    print(baselines.table(res))
    print(f"results: {out}")


def merge(folders: list[Path], out: Path | None) -> int:
    if out is None:
        cli.fail("--merge needs --out: the new folder the joined results go to")
    try:
        check_new_folder(out)
        missing = [str(f) for f in folders if not (f / "baselines.json").exists()]
        if missing:
            raise RunFolderError(f"--merge: no baselines.json (a finished run) in {', '.join(missing)}")
        res = baselines.merge([json.loads((f / "baselines.json").read_text()) for f in folders])
    except (RunFolderError, ValueError) as err:
        cli.fail(str(err))
    out.mkdir(parents=True, exist_ok=True)
    res["merged_from"] = [str(f) for f in folders]
    write(out, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
