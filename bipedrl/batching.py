"""Batched environment calls: ``jax.vmap`` over environments, in chunks on the CPU.

jaxlib 0.10's CPU LAPACK kernels (the batched Cholesky factorisations inside MJX's step and
reset) split a large batch into tasks on XLA's intra-op thread pool and wait for them from a
thread of that same pool. When as many factorisations run at once as the pool has threads
(two on a 2-core machine), every thread waits and none runs the tasks: the computation hangs
with the CPU idle. On this project's 2-core machine a batch of 608 biped4 or 384 biped6
environments hung within 20 steps; 600 and 256 did not. Below that size the kernel does not
split the batch, so running the environments in chunks of :data:`CPU_CHUNK` avoids the hang.
Other backends (GPU, TPU) get the plain ``jax.vmap``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

#: Most environments one batched call handles at once on the CPU (safe for both robots).
CPU_CHUNK = 256


def chunk_layout(n: int, limit: int) -> tuple[int, int]:
    """``(chunks, size)``: the fewest chunks of at most ``limit`` rows that cover ``n`` rows,
    each of ``size`` rows (``chunks * size >= n``; the last chunk is padded)."""
    if n < 1 or limit < 1:
        raise ValueError(f"n={n} and limit={limit} must both be >= 1")
    chunks = -(-n // limit)
    return chunks, -(-n // chunks)


def vmap_envs(fn: Callable[..., Any], limit: int | None = None) -> Callable[..., Any]:
    """``jax.vmap(fn)`` over the leading axis of every argument, run in chunks on the CPU.

    On the CPU backend, more than ``limit`` (default :data:`CPU_CHUNK`) rows go through
    ``jax.vmap(fn)`` one chunk at a time inside a ``lax.scan``; the rows are split evenly and
    the last chunk is padded with copies of the last row, whose results are dropped. Each
    row's result does not depend on the others, so the output is the plain ``vmap``'s.

    Args:
        fn: a function of one environment's arguments (pytrees of arrays).
        limit: most rows per chunk on the CPU.

    Returns:
        ``batched(*args) -> outputs`` with the leading axis ``N`` of ``args`` on every output.
    """
    batched = jax.vmap(fn)

    def run(*args: Any) -> Any:
        cap = CPU_CHUNK if limit is None else limit
        n = jax.tree.leaves(args)[0].shape[0]
        if n <= cap or jax.default_backend() != "cpu":
            return batched(*args)
        chunks, size = chunk_layout(n, cap)
        rows = jnp.minimum(jnp.arange(chunks * size), n - 1)

        def split(x: jax.Array) -> jax.Array:
            x = x if chunks * size == n else x[rows]
            return x.reshape((chunks, size, *x.shape[1:]))

        out = jax.lax.map(lambda a: batched(*a), jax.tree.map(split, args))
        return jax.tree.map(lambda y: y.reshape((chunks * size, *y.shape[2:]))[:n], out)

    return run
