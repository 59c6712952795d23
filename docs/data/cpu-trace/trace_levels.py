"""Where the tracing of an MJX evaluation goes: one rollout unbatched, one vmap (an evaluation), the runs' vmap
around it. IMPL=jax|warp python docs/data/cpu-trace/trace_levels.py flat|rough (smoke shapes, this CPU)."""
import sys, time
import mjx_hexapod  # noqa
import jax, jax.numpy as jnp
from mjx_hexapod import cli, rollout
from mjx_hexapod.task import HexapodTask
terrain = sys.argv[1]
import os
from mjx_hexapod.config import override
cfg = override(cli.preset_config("smoke"), {"control.mjx_impl": os.environ.get("IMPL", "jax")})
task = HexapodTask(terrain, 0, cfg, backend="mjx")
pop2 = jax.vmap(lambda k: task.random(k, 4))(jax.random.split(jax.random.key(0), 2))
pop = task.random(jax.random.key(0), 4)
keys = jax.random.split(jax.random.key(1), 2)
one = jax.tree.map(lambda x: x[0], pop)
qpos = jnp.tile(task.qpos0, (4, 1))
cases = {
  "runs vmap + evaluate": (lambda p, k: jax.vmap(lambda x, kk: task.evaluate(x, kk))(p, k), (pop2, keys)),
  "evaluate (one vmap)": (lambda p, k: task.evaluate(p, k), (pop, keys[0])),
  "one rollout, no vmap": (lambda c, q: rollout._mjx_rollout_one(task.mx, task.ground, c, q, cfg, False), (one, task.qpos0)),
}
for name, (f, args) in cases.items():
    ts = []
    for i in range(2):
        jax.clear_caches(); t = time.time(); jax.make_jaxpr(f)(*args); ts.append(time.time() - t)
    print(f"{terrain} {name}: trace {ts[0]:.2f} / {ts[1]:.2f} s", flush=True)
