"""Replay buffer that lives on the device: pure, jittable ``init`` / ``add`` / ``sample``.

The buffer is time-major per environment: every leaf of ``ReplayState.data`` has shape
``(rows, num_envs, ...)`` and one vector step writes one row. Looking down a column gives an
environment's transitions in time order, so n-step returns need no bookkeeping, and the
environment axis can be sharded across devices: :func:`sample` reads the number of rows and
columns from the arrays it is given, so each device samples its own columns.

Row ``state.row`` is the write head: the next row to write and, once the buffer has wrapped,
the oldest one. A sampled n-step window never crosses it, so every window is ``n`` consecutive
steps of one environment.

Each observation is stored once. A step's successor is the next row's observation in the same
column (for the newest row, ``ReplayState.pending``), except after a step that ended its
episode: a terminal step needs none (its value is not bootstrapped), and a truncated one
(done, not terminal) keeps its true successor, from before the auto-reset, in a small ring
per column (``ReplayState.final``). An environment truncates at most once per episode, so
``rows`` consecutive rows of a column hold at most ``(rows - 1) // truncation_gap + 1``
truncated steps: the ring has that many entries (:func:`init`) and never overwrites one
that a stored row still points to.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct


class Transition(NamedTuple):
    """One environment step, as stored.

    Shapes are those of one environment; :func:`add` takes them with a leading ``num_envs``
    axis.

    Attributes:
        obs: observation the action was chosen from, shape ``(D,)``, or any pytree of arrays
            (the biped's binary flags are int8; a rich observation may be a
            :class:`CompactObs`).
        action: joint-action index, int32, shape ``()``.
        reward: reward of the step, float32, shape ``()``.
        next_obs: observation the step led to, from before any auto-reset, stored as ``obs``.
        terminal: bool, the episode ended in a true terminal state: do not bootstrap from
            ``next_obs``.
        done: bool, the episode ended here for any reason (terminal or timeout); n-step
            returns stop at it.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminal: jax.Array
    done: jax.Array


class Stored(NamedTuple):
    """What one row of the buffer keeps of a :class:`Transition`: all but ``next_obs``.

    Attributes:
        obs: as in :class:`Transition`.
        action: as in :class:`Transition`.
        reward: as in :class:`Transition`.
        terminal: as in :class:`Transition`.
        done: as in :class:`Transition`.
        slot: int32, the column's entry of ``ReplayState.final`` that holds this step's
            successor when it was truncated (``done`` and not ``terminal``); unused otherwise.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    terminal: jax.Array
    done: jax.Array
    slot: jax.Array


class CompactObs(NamedTuple):
    """A float observation stored in 1 or 2 bytes a value instead of 4 (:func:`pack_obs`).

    Attributes:
        flags: the leading ``-1/0/1`` flags, int8, shape ``(F,)`` (exact).
        rest: the remaining values, float16, shape ``(D - F,)`` (11 significant bits).
    """

    flags: jax.Array
    rest: jax.Array


#: Largest finite float16; :func:`pack_obs` clips to it so that nothing is stored as inf.
FLOAT16_MAX = 65504.0


def pack_obs(obs: jax.Array, flags: int) -> CompactObs:
    """Split a float observation ``(..., D)`` whose first ``flags`` values are ``-1/0/1``.

    The flags are kept exactly as int8; the other values are clipped to
    ``±``:data:`FLOAT16_MAX` and rounded to float16 (relative error at most 2**-11). The
    biped's physics quantities stay far inside that range: a joint speed above
    ``env.MAX_QVEL`` (1,000) ends the episode as a physics fault. float16 rather than
    bfloat16: XLA's CPU backend writes a bfloat16 row into the buffer by converting the
    whole buffer, thousands of times slower than float16 (``benchmarks/replay_write.py``).
    """
    rest = jnp.clip(obs[..., flags:], -FLOAT16_MAX, FLOAT16_MAX).astype(jnp.float16)
    return CompactObs(flags=obs[..., :flags].astype(jnp.int8), rest=rest)


def unpack_obs(packed: CompactObs) -> jax.Array:
    """The float32 observation ``(..., D)`` of :func:`pack_obs`."""
    return jnp.concatenate(
        [packed.flags.astype(jnp.float32), packed.rest.astype(jnp.float32)], axis=-1
    )


class Batch(NamedTuple):
    """A sampled minibatch of n-step transitions.

    Attributes:
        obs: observations at the start of each window, shape ``(B, D)``, as stored (each leaf
            of a stored pytree with a leading ``B``).
        action: actions taken from ``obs``, int32, shape ``(B,)``.
        reward: discounted sum of the rewards of the included steps, float32, shape ``(B,)``.
        discount: ``gamma**k * (1 - terminal)`` of the last included step, ``k`` the number of
            included steps, float32, shape ``(B,)``; multiply the bootstrap value by it.
        next_obs: ``next_obs`` of the last included step, shaped and stored as ``obs``.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    discount: jax.Array
    next_obs: jax.Array


@struct.dataclass
class ReplayState:
    """The buffer's contents and write positions.

    Attributes:
        data: stored steps, every leaf shaped ``(rows, num_envs, ...)``.
        final: successors of truncated steps, shaped ``(final_rows, num_envs, ...)`` as
            ``data.obs``; a ring per column.
        pending: ``next_obs`` of the newest row, shaped ``(num_envs, ...)``: the successor
            that no row holds yet.
        head: int32 ``(num_envs,)``, each column's next entry of ``final`` to write.
        row: int32, the next row to write (the oldest row once the buffer is full).
        filled: int32, rows written so far, saturating at ``rows``.
    """

    data: Stored
    final: Any
    pending: Any
    head: jax.Array
    row: jax.Array
    filled: jax.Array


def _row(t: Transition, slot: Any) -> Stored:
    """What a row keeps of ``t``: all but ``next_obs``, and the ring ``slot``."""
    return Stored(t.obs, t.action, t.reward, t.terminal, t.done, slot)


def init(sample: Transition, rows: int, num_envs: int, truncation_gap: int = 1) -> ReplayState:
    """An empty buffer of ``rows * num_envs`` transitions.

    Args:
        sample: one unbatched transition (arrays or ``jax.ShapeDtypeStruct``), whose shapes and
            dtypes every stored leaf takes; its values are not used.
        rows: vector steps held (``capacity // num_envs``).
        num_envs: environments stepped together (columns).
        truncation_gap: the fewest steps from one truncated step to the next in one
            environment (an episode's length, for the biped; 1 if unknown). Sizes
            ``final`` at ``(rows - 1) // truncation_gap + 1`` entries per column.

    Returns:
        A zero-filled state with ``row = filled = 0``.
    """
    if rows < 1 or num_envs < 1:
        raise ValueError(f"rows={rows} and num_envs={num_envs} must both be >= 1")
    if truncation_gap < 1:
        raise ValueError(f"truncation_gap={truncation_gap} must be >= 1")
    stored = _row(sample, jax.ShapeDtypeStruct((), jnp.int32))

    def zeros(length: int, tree: Any) -> Any:
        return jax.tree.map(lambda x: jnp.zeros((length, num_envs, *x.shape), x.dtype), tree)

    return ReplayState(
        data=zeros(rows, stored),
        final=zeros((rows - 1) // truncation_gap + 1, sample.obs),
        pending=jax.tree.map(lambda x: jnp.zeros((num_envs, *x.shape), x.dtype), sample.obs),
        head=jnp.zeros((num_envs,), jnp.int32),
        row=jnp.int32(0),
        filled=jnp.int32(0),
    )


def add(state: ReplayState, batch: Transition) -> ReplayState:
    """Write one vector step as the newest row, overwriting the oldest once full.

    Args:
        state: the buffer.
        batch: one transition per environment, leaves shaped ``(num_envs, ...)``.

    Returns:
        The buffer with the row written (and, for each truncated step, its ``next_obs`` in
        its column's ring), ``row`` advanced and ``filled`` counted.
    """
    rows = state.data.action.shape[0]
    final_rows, num_envs = jax.tree.leaves(state.final)[0].shape[:2]
    truncated = batch.done & ~batch.terminal
    data = jax.tree.map(
        lambda buf, x: buf.at[state.row].set(x), state.data, _row(batch, state.head)
    )
    # Only truncated steps write their ring entry: the others aim past its end and drop.
    entry = jnp.where(truncated, state.head, final_rows)
    column = jnp.arange(num_envs)

    def keep(ring: jax.Array, x: jax.Array) -> jax.Array:
        return ring.at[entry, column].set(x, mode="drop")

    return state.replace(
        data=data,
        final=jax.tree.map(keep, state.final, batch.next_obs),
        pending=batch.next_obs,
        head=(state.head + truncated.astype(jnp.int32)) % final_rows,
        row=(state.row + 1) % rows,
        filled=jnp.minimum(state.filled + 1, rows),
    )


def nbytes(state: ReplayState) -> int:
    """Bytes of device memory the buffer takes, every array together."""
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state))


def bytes_per_transition(state: ReplayState) -> float:
    """:func:`nbytes` over the transitions held (``rows * num_envs``)."""
    rows, num_envs = state.data.action.shape[:2]
    return nbytes(state) / (rows * num_envs)


def sample(
    state: ReplayState,
    key: jax.Array,
    batch_size: int,
    n_step: int,
    gamma: float,
    absorbing: bool = False,
) -> Batch:
    """Sample n-step transitions uniformly over (start row, environment).

    A start row is eligible when its window of ``n_step`` rows lies among the filled rows
    without crossing the write head; there are ``filled - n_step + 1`` such rows. The caller
    must not sample before ``filled >= n_step``: until then the batch is read from the zeroed
    oldest row and means nothing.

    Within a window the return stops after the first step whose ``done`` is set: with ``k``
    steps included, ``reward = sum_{j<k} gamma**j r_j`` and
    ``discount = gamma**k * (1 - terminal_{k-1})``, so a timeout (done, not terminal)
    bootstraps from its ``next_obs`` and a terminal step does not.

    With ``absorbing``, a terminal step leads to an absorbing state that pays the terminal
    reward ``r_T`` at every later step: a window ending in it adds
    ``gamma**k * r_T / (1 - gamma)`` to its return (its discount stays 0).

    Args:
        state: the buffer; its shapes give ``rows`` and ``num_envs``.
        key: PRNG key.
        batch_size: ``B``, samples drawn with replacement (static).
        n_step: steps per window, ``>= 1`` (static).
        gamma: discount per step, ``< 1`` with ``absorbing``.
        absorbing: repeat each terminal reward forever after its step (static).

    Returns:
        A :class:`Batch` of ``B`` transitions.
    """
    rows, num_envs = state.data.action.shape[:2]
    key_row, key_env = jax.random.split(key)
    oldest = (state.row - state.filled) % rows
    starts = jnp.maximum(state.filled - n_step + 1, 1)
    offset = jax.random.randint(key_row, (batch_size,), 0, starts)
    env = jax.random.randint(key_env, (batch_size,), 0, num_envs)
    first = (oldest + offset) % rows
    window = (first[:, None] + jnp.arange(n_step)) % rows  # (B, n)
    column = env[:, None]
    reward = state.data.reward[window, column].astype(jnp.float32)  # (B, n)
    done = state.data.done[window, column].astype(bool)
    terminal = state.data.terminal[window, column].astype(bool)
    # Step j is included while no earlier step of the window ended its episode.
    included = jnp.cumprod(
        jnp.concatenate([jnp.ones((batch_size, 1), bool), ~done[:, :-1]], axis=1), axis=1
    ).astype(jnp.float32)
    g = jnp.asarray(gamma, jnp.float32)
    powers = g ** jnp.arange(n_step, dtype=jnp.float32)
    steps = included.sum(axis=1).astype(jnp.int32)  # k in [1, n]
    last = steps - 1
    last_terminal = jnp.take_along_axis(terminal, last[:, None], axis=1)[:, 0]
    after = g**steps  # discount of whatever follows the window
    discount = after * (1.0 - last_terminal)
    last_row = jnp.take_along_axis(window, last[:, None], axis=1)[:, 0]
    last_done = jnp.take_along_axis(done, last[:, None], axis=1)[:, 0]
    # The successor: the next row's observation (pending for the newest row), or the ring's
    # entry after a truncation.
    truncated = last_done & ~last_terminal
    newest = last_row == (state.row - 1) % rows
    slot = state.data.slot[last_row, env]

    def successor(obs: jax.Array, ring: jax.Array, pending: jax.Array) -> jax.Array:
        def expand(mask: jax.Array) -> jax.Array:
            return mask.reshape(mask.shape + (1,) * (obs.ndim - 2))

        after = jnp.where(expand(newest), pending[env], obs[(last_row + 1) % rows, env])
        return jnp.where(expand(truncated), ring[slot, env], after)

    ret = (included * powers * reward).sum(axis=1)
    if absorbing:
        last_reward = jnp.take_along_axis(reward, last[:, None], axis=1)[:, 0]
        ret = ret + last_terminal * after * last_reward / (1.0 - g)
    return Batch(
        obs=jax.tree.map(lambda x: x[first, env], state.data.obs),
        action=state.data.action[first, env],
        reward=ret,
        discount=discount.astype(jnp.float32),
        next_obs=jax.tree.map(successor, state.data.obs, state.final, state.pending),
    )
