"""The paper's experiment: source task on flat ground, transfer, target task on rough ground.

    python experiments/transfer.py --seeds 5                 # paper preset (Table II, 1000 generations)
    python experiments/transfer.py --preset quick            # a few minutes on a 2-core CPU
    python experiments/transfer.py --resume runs/20261213-2300   # continue an interrupted run

Everything is in the package (mjx_hexapod.cli / pipeline / analysis / writers); this script only parses arguments.
"""

import sys

import mjx_hexapod  # noqa: F401  (applies the CPU hang guard before jax starts)
from mjx_hexapod.cli import main

if __name__ == "__main__":
    sys.exit(main(description=__doc__))
