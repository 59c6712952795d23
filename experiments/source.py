"""Source task only: evolve gaits on flat terrain for S independent runs and G generations.

    python experiments/source.py --preset quick --seeds 4 --generations 50

Each seed is one independent MGG run (``--source-trials`` runs per seed); all
runs advance together in one compiled program. Writes results.json with
``source.best`` / ``source.mean`` ``[runs][generations + 1]``,
``source.posture_counts`` ``[runs][generations + 1][4]``, ``evaluations`` and
the config, plus Fig. 10 and 11.
"""

import sys

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod.cli import main

if __name__ == "__main__":
    sys.exit(main(description=__doc__, tasks=("source",)))
