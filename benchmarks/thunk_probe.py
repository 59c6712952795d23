"""Does this jaxlib's XLA take ``xla_gpu_experimental_aot_compiled_thunks``, and what does loading a
serialized executable back cost (what JAX's compilation cache does on a read)?

    python benchmarks/thunk_probe.py --json OUT.json [--ops 400]

Compiles a program of ``--ops`` small distinct fusions three times: with XLA's defaults, with the compile
option (entries that keep XLA's thunks, so a load need not emit them again: docs/performance.md, "What a
read is made of"), and with the defaults again; serializes each (``jax.experimental.serialize_executable``,
the cache's own path), loads it back three times and checks the loaded program gives the same numbers.
Prints and writes, per variant, the compile time, the serialized size and the load times, or the error
(e.g. "No such compile option" from the XLA of jaxlib 0.11.2 on an H100).
"""

import argparse
import json
import time

import mjx_hexapod  # noqa: F401  (CPU hang guard before jax)
import jax
import jax.numpy as jnp
from jax.experimental import serialize_executable

OPTION = "xla_gpu_experimental_aot_compiled_thunks"


def program(ops: int):
    def f(x):
        for i in range(ops):
            x = jnp.sin(x * (1.0 + i * 1e-3)) + jnp.roll(x, i % 7 + 1) * 0.5
            if i % 3 == 0:
                x = x @ x.T * 1e-3
        return x
    return f


def probe(ops: int = 400, loads: int = 3, option: str = OPTION) -> dict:
    f, x = program(ops), jnp.ones((64, 64))
    out = {"backend": jax.default_backend(), "jax": jax.__version__, "ops": ops}
    for name, options in (("default", None), ("thunks", {option: True}), ("default_again", None)):
        t = time.perf_counter()
        try:
            compiled = jax.jit(f).lower(x).compile(options)
        except Exception as err:  # the option unknown to this XLA
            out[name] = {"error": f"{type(err).__name__}: {err}"[:300]}
            print(name, out[name], flush=True)
            continue
        seconds = time.perf_counter() - t
        ref = compiled(x)
        payload, in_tree, out_tree = serialize_executable.serialize(compiled)
        times = []
        for _ in range(loads):
            t = time.perf_counter()
            loaded = serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
            times.append(round(time.perf_counter() - t, 4))
        out[name] = {"compile_s": round(seconds, 3), "bytes": len(payload), "load_s": times,
                     "same": bool(jnp.array_equal(loaded(x), ref))}
        print(name, out[name], flush=True)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ops", type=int, default=400, help="small fusions in the program (default 400)")
    p.add_argument("--json", help="write the figures here")
    a = p.parse_args(argv)
    if a.ops < 1:
        p.error(f"--ops {a.ops}: allowed 1 or more")
    out = probe(a.ops)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
