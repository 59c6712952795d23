"""How long tracing a vmapped MJX evaluation takes, with the rollout's scan carries as they are or all batched
from the start (the scan batching rule's fixpoint then ends after one pass). Usage: python docs/data/cpu-trace/trace_time.py asis|batched flat|rough"""
import sys, time
import mjx_hexapod  # noqa
import jax, jax.numpy as jnp
from mjx_hexapod import cli, rollout
from mjx_hexapod.task import HexapodTask
from mjx_hexapod.config import override

mode, terrain = sys.argv[1], sys.argv[2]
if mode == "batched":
    orig_scan = jax.lax.scan
    def scan_batched_init(f, init, xs=None, length=None, **kw):
        # mark every carry leaf as depending on xs's first element (batched wherever xs is)
        if xs is not None:
            probe = jax.tree.leaves(xs)[0]
            p0 = (probe.reshape(-1)[0] * 0)
            def mark(x):
                if jnp.issubdtype(x.dtype, jnp.floating): return x + p0.astype(x.dtype)
                if jnp.issubdtype(x.dtype, jnp.integer): return x + p0.astype(x.dtype)
                if x.dtype == jnp.bool_: return x | (p0 != 0)
                return x
            init = jax.tree.map(mark, init)
        return orig_scan(f, init, xs, length=length, **kw)
    rollout.jax.lax.scan = scan_batched_init  # the module's jax is the same object: patches jax.lax.scan
cfg = cli.preset_config("smoke")
task = HexapodTask(terrain, 0, cfg, backend="mjx")
pop = jax.vmap(lambda k: task.random(k, 4))(jax.random.split(jax.random.key(0), 2))
keys = jax.random.split(jax.random.key(1), 2)
f = lambda p, k: jax.vmap(lambda x, kk: task.evaluate(x, kk))(p, k)
for i in range(2):
    jax.clear_caches()
    t = time.time(); jaxpr = jax.make_jaxpr(f)(pop, keys); dt = time.time() - t
    print(mode, terrain, f"trace {dt:.2f} s, eqns {len(jaxpr.eqns)}", flush=True)
