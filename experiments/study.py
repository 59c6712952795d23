"""The study: conditions x seeds, one folder with every condition's run (resumable).

    python experiments/study.py --preset study --conditions default cycle_timing --out runs/study   # on a GPU
    python experiments/study.py --preset smoke --conditions default shifted --out runs/study-smoke  # seconds
    python experiments/study.py --conditions all --preset study --out runs/study                  # every ablation
    # over two hosts (GPUs), the same command on each with K = 0 and 1 (runs/study-process1 on host 1):
    python experiments/study.py --preset study --backend mjx --out runs/study \
        --coordinator-address HOST0:12345 --num-processes 2 --process-id K

Each condition is one experiment (experiments/transfer.py) with the fields of
``mjx_hexapod.study.CONDITIONS`` changed; an interrupted study continues where
it stopped when given the same --out. Then ``python experiments/report.py
runs/study --out docs/results.md`` writes the report. Every config field is
also an option here (applied to every condition).
"""

import sys

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod import cli, pipeline, study
from mjx_hexapod.config import ConfigError
from mjx_hexapod.store import RunFolderError


def main(argv=None) -> int:
    parser = cli.build_parser(__doc__, preset_default="study")
    parser.add_argument("--conditions", nargs="+", default=["default"],
                        help=f"conditions to run, or 'all': {', '.join(study.CONDITIONS)}")
    parser.add_argument("--no-share-source", action="store_true",
                        help="evolve every condition's source task anew (default: a condition that differs from "
                             "a finished one only in target-task fields takes over its source task)")
    parser.add_argument("--no-share-scratch", action="store_true",
                        help="evolve every condition's scratch runs anew (default: a condition that differs from "
                             "a finished one only in transfer fields takes over its scratch runs as well)")
    cli.add_process_options(parser)
    args = parser.parse_args(argv)
    conditions = list(study.CONDITIONS) if args.conditions == ["all"] else args.conditions
    if not args.out:
        cli.fail("--out is required: the study's folder (an existing one is continued)")
    if args.resume:
        cli.fail("--resume: give the study's folder as --out (the same command continues it)")
    try:
        base = cli.config_from_args(args)
        for c in conditions:
            cfg = study.condition_config(base, c)
            # every condition's runs split evenly over the processes (the scratch half alone where taken over)
            for shared in {False, not args.no_share_scratch}:
                pipeline.check_processes(cfg, cfg.experiment.backend, ("source", "target"), shared,
                                         n=args.num_processes)
        out = cli.start_processes(args) or args.out
    except (ConfigError, RunFolderError, ValueError) as err:
        cli.fail(str(err))
    try:
        index = study.run_study(out, base, conditions, base.experiment.backend, progress=not args.no_progress,
                                share_source=not args.no_share_source, share_scratch=not args.no_share_scratch)
    except pipeline.Interrupted as err:
        print(f"{err.stopped}\nstudy interrupted: the same command (same --out) continues it with this condition",
              file=sys.stderr, flush=True)
        return 130
    except RunFolderError as err:
        cli.fail(str(err))
    print(f"study folder: {out} ({', '.join(index['conditions'])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
