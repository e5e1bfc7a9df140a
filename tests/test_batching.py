"""Batched environment calls in chunks on the CPU (``bipedrl.batching``)."""

from __future__ import annotations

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
