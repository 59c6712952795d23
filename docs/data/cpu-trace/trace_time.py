"""How long tracing a runs-vmapped MJX evaluation takes with the rollout's scan carries batched from the start
(``asis``: rollout.batched_from_start, as the package has it) or as before it (``before``: the carries as they
come, so vmap's scan rule batches each body twice). Usage, smoke shapes on this CPU (IMPL jax or warp):

    REPEATS=4 MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python docs/data/cpu-trace/trace_time.py before|asis flat|rough [IMPL]
"""
import os
import sys
import time

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
from mjx_hexapod import cli, rollout
from mjx_hexapod.config import override
from mjx_hexapod.task import HexapodTask

mode, terrain = sys.argv[1], sys.argv[2]
impl = sys.argv[3] if len(sys.argv) > 3 else "jax"
if mode == "before":
    rollout.batched_from_start = lambda tree, like: tree
elif mode != "asis":
    sys.exit(f"mode {mode!r}: asis or before")
cfg = override(cli.preset_config("smoke"), {"control.mjx_impl": impl})
task = HexapodTask(terrain, 0, cfg, backend="mjx")
pop = jax.vmap(lambda k: task.random(k, 4))(jax.random.split(jax.random.key(0), 2))
keys = jax.random.split(jax.random.key(1), 2)
f = lambda p, k: jax.vmap(lambda x, kk: task.evaluate(x, kk))(p, k)
for i in range(int(os.environ.get("REPEATS", "2"))):
    jax.clear_caches()
    t = time.time()
    jax.make_jaxpr(f)(pop, keys)
    print(mode, terrain, impl, f"trace {time.time() - t:.2f} s", flush=True)
