"""Batched environment calls in chunks on the CPU (``bipedrl.batching``)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bipedrl
from bipedrl import batching


def _row(x: dict, k: jax.Array) -> dict:
    """One row's result; ``empty`` has a zero-size trailing axis, as some MJX fields do."""
    return {"y": jnp.tanh(x["a"]) * k, "s": jnp.sum(x["a"]) + k, "empty": x["empty"] * k}


@pytest.mark.parametrize(("n", "limit"), [(7, 3), (9, 3), (5, 5), (1, 4)])
def test_chunked_matches_vmap(n: int, limit: int) -> None:
    x = {
        "a": jnp.arange(n * 4, dtype=jnp.float32).reshape(n, 4) / 10,
        "empty": jnp.zeros((n, 0)),
    }
    k = jnp.arange(n, dtype=jnp.float32)
    want = jax.vmap(_row)(x, k)
    got = jax.jit(batching.vmap_envs(_row, limit=limit))(x, k)
    for name in want:
        assert got[name].shape == want[name].shape
        np.testing.assert_allclose(got[name], want[name], rtol=1e-6)


def test_chunks_only_above_the_limit() -> None:
    """Above the limit the rows go through a scan of chunks; at or below it, one plain vmap."""
    x = {"a": jnp.ones((6, 2)), "empty": jnp.zeros((6, 0))}
    k = jnp.ones((6,))
    chunked = str(jax.make_jaxpr(batching.vmap_envs(_row, limit=4))(x, k))
    plain = str(jax.make_jaxpr(batching.vmap_envs(_row, limit=6))(x, k))
    assert "scan" in chunked
    assert "scan" not in plain


@pytest.mark.parametrize(
    ("n", "limit", "want"),
    [(1000, 256, (4, 250)), (608, 256, (3, 203)), (256, 256, (1, 256)), (3, 8, (1, 3))],
)
def test_chunk_layout(n: int, limit: int, want: tuple[int, int]) -> None:
    chunks, size = batching.chunk_layout(n, limit)
    assert (chunks, size) == want
    assert size <= limit and chunks * size >= n > (chunks - 1) * size


@pytest.mark.parametrize(("robot", "want"), [("biped4", 600), ("biped6", 347)])
def test_cpu_limit_is_the_largest_batch_jaxlib_does_not_split(robot: str, want: int) -> None:
    """600 biped4 and 347 biped6 environments ran on 2 cores; 608 and 384 hung."""
    env = bipedrl.make_env(robot, "front")
    assert batching.cpu_limit(env) == want
    assert want * env.spec.model.nv**3 <= batching.SPLIT_COST < (want + 1) * env.spec.model.nv**3


def test_cpu_limit_of_an_env_without_a_model() -> None:
    assert batching.cpu_limit(object()) == batching.CPU_CHUNK


def test_chunk_layout_refuses_empty() -> None:
    with pytest.raises(ValueError, match="n=0"):
        batching.chunk_layout(0, 4)


def test_large_cpu_batch_does_not_hang() -> None:
    """1,024 biped4 environments for 20 actions on the CPU: with jaxlib 0.10's batched LAPACK
    kernels a plain ``vmap`` of this size hangs on a 2-core machine (``bipedrl.batching``)."""
    code = textwrap.dedent(
        """
        import jax, jax.numpy as jnp
        import bipedrl
        from bipedrl.batching import cpu_limit, vmap_envs
        env = bipedrl.make_env("biped4", "front")
        n = 1024
        step = vmap_envs(env.step, cpu_limit(env))

        @jax.jit
        def run(key):
            s = vmap_envs(env.reset, cpu_limit(env))(jax.random.split(key, n))
            a = jnp.zeros((n,), jnp.int32)
            s = jax.lax.fori_loop(0, 20, lambda i, s: step(s, a), s)
            return s.obs.shape[0], jnp.isfinite(s.reward).all()

        rows, finite = run(jax.random.PRNGKey(0))
        assert int(rows) == n and bool(finite)
        print("ok")
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("ok")
