"""Where a read of JAX's persistent compilation cache goes: the file read and the decompression, timed for
the largest entries of a cache folder, beside their sizes.

    python benchmarks/cache_read.py ~/.cache/mjx_hexapod/jax [--top 6] [--json OUT.json]

JAX times a cache read (``/jax/compilation_cache/cache_retrieval_time_sec``, the ``read_s`` of
``benchmarks/compile_time.py``) as three parts: reading the entry, decompressing it (zstd where Python has
``compression.zstd`` or the ``zstandard`` package, else zlib: ``jax._src.compilation_cache``) and
deserializing the executable onto the device. This script times the first two for each entry, the
codec JAX would use here, and zlib beside it; what a ``read_s`` holds beyond them is the deserialization.
The entries' names begin with the program's (``jit_chunk_stored-...``), so each row can be set beside the
same program's ``read_s`` in a run's ``compile_time.py`` JSON. Each entry is read twice and the second
timing kept (the first puts it in the page cache, as a repeated run finds it after the first run wrote it).
"""

import argparse
import json
import time
import zlib
from pathlib import Path

from jax._src import compilation_cache


def codec() -> str:
    """The decompression JAX's cache uses in this Python."""
    if getattr(compilation_cache, "zstd", None) is not None:
        return "zstd (compression.zstd)"
    if getattr(compilation_cache, "zstandard", None) is not None:
        return "zstd (zstandard)"
    return "zlib"


def timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def entry_row(path: Path) -> dict:
    path.read_bytes()  # into the page cache
    data, read_s = timed(path.read_bytes)
    raw, decompress_s = timed(compilation_cache.decompress_executable, data)
    row = {"entry": path.name, "program": path.name.split("-")[0], "stored_mb": round(len(data) / 1e6, 3),
           "executable_mb": round(len(raw) / 1e6, 3), "file_read_s": round(read_s, 4),
           "decompress_s": round(decompress_s, 4)}
    if codec() != "zlib":  # what zlib would cost for the same executable, for comparison
        packed = zlib.compress(raw)
        row["zlib_decompress_s"] = round(timed(zlib.decompress, packed)[1], 4)
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cache", type=Path, help="a JAX compilation cache folder")
    p.add_argument("--top", type=int, default=6, help="how many of the largest entries (default 6)")
    p.add_argument("--json", type=Path, help="write the rows here")
    a = p.parse_args(argv)
    if a.top < 1:
        p.error(f"--top {a.top}: allowed 1 or more")
    if not a.cache.is_dir():
        p.error(f"{a.cache}: not a folder")
    entries = sorted((f for f in a.cache.iterdir() if f.is_file() and f.name.endswith("-cache")),
                     key=lambda f: f.stat().st_size, reverse=True)
    if not entries:
        p.error(f"{a.cache}: no cache entries (files named *-cache)")
    rows = [entry_row(f) for f in entries[: a.top]]
    total_mb = sum(f.stat().st_size for f in entries) / 1e6
    print(f"{a.cache}: {len(entries)} entries, {total_mb:.1f} MB stored; JAX decompresses with {codec()}")
    for r in rows:
        extra = f", zlib {r['zlib_decompress_s']:.3f} s" if "zlib_decompress_s" in r else ""
        print(f"  {r['program']:<36} {r['stored_mb']:8.2f} MB stored, {r['executable_mb']:8.2f} MB executable: "
              f"file read {r['file_read_s']:.3f} s, decompress {r['decompress_s']:.3f} s{extra}", flush=True)
    if a.json:
        a.json.write_text(json.dumps({"cache": str(a.cache), "entries": len(entries),
                                      "stored_mb": round(total_mb, 3), "codec": codec(), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
