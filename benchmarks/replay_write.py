"""Replay-buffer row writes and sampled reads per stored dtype, on the default device.

Times ``--steps`` consecutive row writes (``buffer.at[row].set``, as ``replay.add`` does) and
as many sampled reads of ``--batch`` rows, inside one jitted ``lax.scan`` with the buffer
donated, for a buffer of ``--rows`` x ``--envs`` x ``--width`` values in each dtype. It shows
why ``replay.compact_obs`` stores float16 and not bfloat16: XLA's CPU backend writes a
bfloat16 row by converting the whole buffer (session 15).

    python benchmarks/replay_write.py                 # 1M transitions of 22 values
    python benchmarks/replay_write.py --quick         # CI smoke test (not a measurement)
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from bipedrl.bench import machine, write_json

DTYPES = {"float32": jnp.float32, "float16": jnp.float16, "bfloat16": jnp.bfloat16}


def time_buffer(dtype, rows: int, envs: int, width: int, steps: int, batch: int) -> dict:
    """Seconds for ``steps`` row writes and for ``steps`` sampled reads, each its own scan."""

    def scan(write: bool):
        def body(carry, i):
            buf, row = carry
            out = jnp.float32(0)
            if write:
                buf = buf.at[row].set(jnp.full((envs, width), i, jnp.float32).astype(dtype))
            else:
                key = jax.random.fold_in(jax.random.PRNGKey(0), row)
                r = jax.random.randint(key, (batch,), 0, rows)
                e = jax.random.randint(jax.random.fold_in(key, 1), (batch,), 0, envs)
                out = buf[r, e].astype(jnp.float32).sum()
            return (buf, (row + 1) % rows), out

        run = jax.jit(
            lambda c: jax.lax.scan(body, c, jnp.arange(steps, dtype=jnp.float32)), donate_argnums=0
        )
        carry = (jnp.zeros((rows, envs, width), dtype), jnp.int32(0))
        carry, _ = jax.block_until_ready(run(carry))  # compile and warm
        t = time.perf_counter()
        jax.block_until_ready(run(carry))
        return time.perf_counter() - t

    return {"write_s": scan(True), "read_s": scan(False)}


def main(argv: Sequence[str] | None = None) -> dict:
    """Parse the options, time every dtype, print a table and return the results."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, default=15625, help="vector steps held (default: 1M / 64)")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--width", type=int, default=22, help="values per observation (biped4: 22)")
    p.add_argument("--steps", type=int, default=250, help="timed writes and reads")
    p.add_argument("--batch", type=int, default=512, help="rows per sampled read")
    p.add_argument("--quick", action="store_true", help="tiny smoke test (not a measurement)")
    p.add_argument("--out", help="write the results as JSON here")
    a = p.parse_args(argv)
    if a.quick:
        a.rows, a.envs, a.steps, a.batch = 64, 4, 4, 8
    rows = []
    for name, dtype in DTYPES.items():
        rows.append(
            {"dtype": name, **time_buffer(dtype, a.rows, a.envs, a.width, a.steps, a.batch)}
        )
        print(
            f"{name:9} {a.steps} writes {rows[-1]['write_s']:9.4f} s   "
            f"{a.steps} reads of {a.batch} {rows[-1]['read_s']:9.4f} s",
            flush=True,
        )
    result = {
        **machine(),
        **{k: getattr(a, k) for k in ("rows", "envs", "width", "steps", "batch")},
        "dtypes": rows,
    }
    write_json(a.out, result)
    return result


if __name__ == "__main__":
    main()
