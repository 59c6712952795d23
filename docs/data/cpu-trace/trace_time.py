"""How long tracing a runs-vmapped MJX evaluation takes, with the rollout's scan carries as they are or all
batched from the start (the scan batching rule's fixpoint then ends after one pass). Usage:
python docs/data/cpu-trace/trace_time.py asis|before|batched|own flat|rough [IMPL] (smoke shapes, this CPU; IMPL jax or warp).

"batched" adds zero times the rollout's start state (batched under both vmaps) to every scan carry leaf traced
inside a rollout, MJX's own scans included: the values are unchanged, the carries batched from the start; "own"
the same for the rollout's own two scans alone (the settling/walk segments and their physics steps). Since
rollout.batched_from_start does "own" in the package (JAX implementation), "asis" is "own" and "before" is
the rollout without it; the figures of "own" and "asis" in docs/performance.md were measured before that."""
import sys, time
import mjx_hexapod  # noqa
import jax, jax.numpy as jnp
from mjx_hexapod import cli, rollout
from mjx_hexapod.config import override
from mjx_hexapod.task import HexapodTask

mode, terrain = sys.argv[1], sys.argv[2]
impl = sys.argv[3] if len(sys.argv) > 3 else "jax"
PROBE = []  # the start state's first element times zero, while a rollout is being traced
if mode in ("batched", "own"):  # own: only the rollout's own two scans (segment, physics_step), not MJX's
    orig_scan, orig_one = jax.lax.scan, rollout._mjx_rollout_one

    def mark(x, p0):
        if not hasattr(x, "dtype"):  # a Python number in a carry: left as it is
            return x
        if jnp.issubdtype(x.dtype, jnp.floating) or jnp.issubdtype(x.dtype, jnp.integer):
            return x + p0.astype(x.dtype)
        return x | (p0 != 0) if x.dtype == jnp.bool_ else x

    def scan_batched_init(f, init, xs=None, length=None, **kw):
        if PROBE and (mode == "batched" or getattr(f, "__name__", "") in ("segment", "physics_step")):
            init = jax.tree.map(lambda x: mark(x, PROBE[-1]), init)
        return orig_scan(f, init, xs, length=length, **kw)

    def one(mx, ground, chromosome, qpos0, config, record_qpos):
        PROBE.append(qpos0[0] * 0)
        try:
            return orig_one(mx, ground, chromosome, qpos0, config, record_qpos)
        finally:
            PROBE.pop()

    jax.lax.scan = scan_batched_init  # every module's jax.lax.scan (MJX's included) is this attribute
    rollout._mjx_rollout_one = one
elif mode == "before":  # the rollout as it was before rollout.batched_from_start (2026-12-25)
    rollout.batched_from_start = lambda tree, like: tree
elif mode != "asis":
    sys.exit(f"mode {mode!r}: asis, before, batched or own")
cfg = override(cli.preset_config("smoke"), {"control.mjx_impl": impl})
task = HexapodTask(terrain, 0, cfg, backend="mjx")
pop = jax.vmap(lambda k: task.random(k, 4))(jax.random.split(jax.random.key(0), 2))
keys = jax.random.split(jax.random.key(1), 2)
f = lambda p, k: jax.vmap(lambda x, kk: task.evaluate(x, kk))(p, k)
for i in range(int(__import__("os").environ.get("REPEATS", "2"))):
    jax.clear_caches()
    t = time.time(); jaxpr = jax.make_jaxpr(f)(pop, keys); dt = time.time() - t
    print(mode, terrain, impl, f"trace {dt:.2f} s", flush=True)
