"""Batched environment calls: ``jax.vmap`` over environments, in chunks on the CPU.

jaxlib 0.10's CPU LAPACK kernels (the batched Cholesky factorisations inside MJX's step and
reset) split a large batch into tasks on XLA's intra-op thread pool and wait for them from a
thread of that same pool. When as many factorisations run at once as the pool has threads
(two on a 2-core machine), every thread waits and none runs the tasks: the computation hangs
with the CPU idle. On this project's 2-core machine a batch of ``n`` environments whose
models have ``nv`` degrees of freedom was split, and could hang, once ``n * nv**3`` passed
:data:`SPLIT_COST`: 600 biped4 environments (``nv`` = 10) ran, 608 hung within 20 steps; 347
and 256 biped6 (``nv`` = 12) ran, 384 hung (``benchmarks/cpu_batch_hang.py``). Running the
environments in chunks below that size avoids the hang, and batches that were never split
run exactly as before (a smaller chunk can round differently and, over an episode, flip a
few outcomes). Other backends (GPU, TPU) get the plain ``jax.vmap``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

#: ``n * nv**3`` above which jaxlib 0.10 splits a batch of ``n`` factorisations of
#: ``nv x nv`` matrices over its thread pool (measured; see the module's docstring).
SPLIT_COST = 600_000
#: Most rows per chunk on the CPU for functions of no known model (:func:`cpu_limit`).
CPU_CHUNK = 256


def cpu_limit(env: Any) -> int:
    """Most environments of ``env`` one batched call runs at once on the CPU: the largest
    batch jaxlib 0.10 does not split, from the model's degrees of freedom
    (``env.spec.model.nv``), else :data:`CPU_CHUNK`. 600 for biped4, 347 for biped6."""
    try:
        nv = int(env.spec.model.nv)
    except AttributeError:
        return CPU_CHUNK
    return max(1, SPLIT_COST // nv**3) if nv else CPU_CHUNK


def chunk_layout(n: int, limit: int) -> tuple[int, int]:
    """``(chunks, size)``: the fewest chunks of at most ``limit`` rows that cover ``n`` rows,
    each of ``size`` rows (``chunks * size >= n``; the last chunk is padded)."""
    if n < 1 or limit < 1:
        raise ValueError(f"n={n} and limit={limit} must both be >= 1")
    chunks = -(-n // limit)
    return chunks, -(-n // chunks)


def vmap_envs(fn: Callable[..., Any], limit: int) -> Callable[..., Any]:
    """``jax.vmap(fn)`` over the leading axis of every argument, run in chunks on the CPU.

    On the CPU backend, more than ``limit`` (an environment's is :func:`cpu_limit`) rows go
    through ``jax.vmap(fn)`` one chunk at a time inside a ``lax.scan``; the rows are split
    evenly and the last chunk is padded with copies of the last row, whose results are
    dropped. Each row's result does not depend on the others, so
    the output is the plain ``vmap``'s up to floating-point rounding.

    Args:
        fn: a function of one environment's arguments (pytrees of arrays).
        limit: most rows per chunk on the CPU, >= 1.

    Returns:
        ``batched(*args) -> outputs`` with the leading axis ``N`` of ``args`` on every output.
    """
    batched = jax.vmap(fn)

    def run(*args: Any) -> Any:
        n = jax.tree.leaves(args)[0].shape[0]
        if n <= limit or jax.default_backend() != "cpu":
            return batched(*args)
        chunks, size = chunk_layout(n, limit)
        pad = chunks * size > n

        def split(x: jax.Array) -> jax.Array:
            x = x[jnp.minimum(jnp.arange(chunks * size), n - 1)] if pad else x
            return x.reshape((chunks, size, *x.shape[1:]))

        out = jax.lax.map(lambda a: batched(*a), jax.tree.map(split, args))
        return jax.tree.map(lambda y: y.reshape((chunks * size, *y.shape[2:]))[:n], out)

    return run
