"""The study: conditions x seeds, one folder with every condition's run (resumable).

    python experiments/study.py --preset study --conditions default cycle_timing --out runs/study   # on a GPU
    python experiments/study.py --preset smoke --conditions default shifted --out runs/study-smoke  # seconds
    python experiments/study.py --conditions all --preset study --out runs/study                  # every ablation

Each condition is one experiment (experiments/transfer.py) with the fields of
``mjx_hexapod.study.CONDITIONS`` changed; an interrupted study continues where
it stopped when given the same --out. Then ``python experiments/report.py
runs/study --out docs/results.md`` writes the report. Every config field is
also an option here (applied to every condition).
"""

import sys

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod import cli, study
from mjx_hexapod.config import ConfigError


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
    args = parser.parse_args(argv)
    conditions = list(study.CONDITIONS) if args.conditions == ["all"] else args.conditions
    try:
        base = cli.config_from_args(args)
        for c in conditions:
            study.condition_config(base, c)
    except (ConfigError, ValueError) as err:
        cli.fail(str(err))
    if not args.out:
        cli.fail("--out is required: the study's folder (an existing one is continued)")
    index = study.run_study(args.out, base, conditions, base.experiment.backend, progress=not args.no_progress,
                            share_source=not args.no_share_source, share_scratch=not args.no_share_scratch)
    print(f"study folder: {args.out} ({', '.join(index['conditions'])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
