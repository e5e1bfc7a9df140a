"""Joint actions: one index in ``[0, 3**motors)`` <-> one direction in {-1, 0, +1} per motor.

Motor ``i`` is base-3 digit ``i`` (least significant first) of the index, with digit
``d`` meaning direction ``d - 1``. The all-zero direction ("hold") is index
``(3**motors - 1) // 2``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np


def num_actions(motors: int) -> int:
    """Number of joint actions for ``motors`` motors (3**motors)."""
    return 3**motors


def hold(motors: int) -> int:
    """Index of the action that holds every motor's target."""
    return (3**motors - 1) // 2


def encode(dirs: Sequence[int] | np.ndarray) -> int:
    """Per-motor directions -> joint-action index.

    Args:
        dirs: shape ``(motors,)``, each -1, 0 or +1.

    Returns:
        The index in ``[0, 3**motors)``.
    """
    d = np.asarray(dirs)
    if d.ndim != 1 or not np.all(np.isin(d, (-1, 0, 1))):
        raise ValueError(f"dirs={d.tolist()!r} must be a 1-D sequence of -1, 0 or +1")
    return int(np.sum((d.astype(np.int64) + 1) * 3 ** np.arange(d.size)))


def decode(index: jax.Array | int, motors: int) -> jax.Array:
    """Joint-action index -> per-motor directions; jittable and vmappable.

    Args:
        index: int array of any shape ``S``, values in ``[0, 3**motors)``.
        motors: number of motors (static).

    Returns:
        int32 array of shape ``S + (motors,)`` with values -1, 0, +1.
    """
    index = jnp.asarray(index, jnp.int32)
    powers = 3 ** jnp.arange(motors, dtype=jnp.int32)
    return (index[..., None] // powers) % 3 - 1
