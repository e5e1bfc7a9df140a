"""Tests of the device replay buffer against a NumPy reference."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedrl import replay

OBS_DIM = 3
ROWS, ENVS = 7, 3


def _sample_transition(obs_dtype: jnp.dtype = jnp.int8) -> replay.Transition:
    return replay.Transition(
        obs=jnp.zeros((OBS_DIM,), obs_dtype),
        action=jnp.int32(0),
        reward=jnp.float32(0.0),
        next_obs=jnp.zeros((OBS_DIM,), obs_dtype),
        terminal=jnp.bool_(False),
        done=jnp.bool_(False),
    )


def _step(t: int, num_envs: int, done: np.ndarray, terminal: np.ndarray) -> replay.Transition:
    """Vector step ``t``: values encode (t, env) so a sample can be traced back to its slot.

    As an environment gives them: ``next_obs`` is step ``t + 1``'s ``obs`` unless the episode
    ended, when it is the state before the reset (here a negative code of its own).
    """
    env = np.arange(num_envs)
    ident = (t * num_envs + env).astype(np.int32)
    nxt = np.where(done, -(ident % 100) - 1, (ident + num_envs) % 100)
    return replay.Transition(
        obs=jnp.asarray(np.repeat((ident % 100)[:, None], OBS_DIM, 1), jnp.int8),
        action=jnp.asarray(ident),
        reward=jnp.asarray(t + env / 100.0, jnp.float32),
        next_obs=jnp.asarray(np.repeat(nxt[:, None], OBS_DIM, 1), jnp.int8),
        terminal=jnp.asarray(terminal),
        done=jnp.asarray(done),
    )


@functools.partial(jax.jit, static_argnames=("batch_size", "n_step", "absorbing"))
def _sample(state, key, batch_size, n_step, gamma, absorbing=False):
    return replay.sample(state, key, batch_size, n_step, gamma, absorbing)


_add = jax.jit(replay.add)


def _fill(rows: int, num_envs: int, steps: int, seed: int = 0):
    """Add ``steps`` vector steps with random done/terminal flags; return state and history."""
    rng = np.random.default_rng(seed)
    state = replay.init(_sample_transition(), rows, num_envs)
    history = []
    for t in range(steps):
        done = rng.random(num_envs) < 0.3
        # Some dones are timeouts (done, not terminal), and terminal implies done.
        terminal = done & (rng.random(num_envs) < 0.5)
        batch = _step(t, num_envs, done, terminal)
        history.append(jax.tree.map(np.asarray, batch))
        state = _add(state, batch)
    return state, history


def _reference(history, t0: int, env: int, n_step: int, gamma: float, absorbing: bool = False):
    """n-step reward, discount and next_obs of the window starting at vector step ``t0``.

    With ``absorbing``, a terminal step's reward is paid again at every later step, forever.
    """
    total, k = 0.0, 0
    for j in range(n_step):
        step = history[t0 + j]
        total += gamma**j * float(step.reward[env])
        k = j + 1
        if step.done[env]:
            break
    last = history[t0 + k - 1]
    if absorbing and last.terminal[env]:
        total += sum(gamma ** (k + i) * float(last.reward[env]) for i in range(2000))
    discount = gamma**k * (1.0 - float(last.terminal[env]))
    return total, discount, last.next_obs[env]


def test_wrap_around_overwrites_oldest():
    state, _ = _fill(ROWS, ENVS, steps=ROWS + 2)
    assert int(state.row) == 2
    assert int(state.filled) == ROWS
    # Rows 0 and 1 now hold the two newest steps; the others still hold steps 2 .. ROWS-1.
    stored_t = np.asarray(state.data.action[:, 0]) // ENVS
    np.testing.assert_array_equal(stored_t, [ROWS, ROWS + 1, *range(2, ROWS)])


def test_filled_counts_before_wrapping():
    state, _ = _fill(ROWS, ENVS, steps=3)
    assert int(state.filled) == 3
    assert int(state.row) == 3


@pytest.mark.parametrize("steps", [3, ROWS, 2 * ROWS - 1])
def test_sampling_only_filled_slots_and_never_across_head(steps):
    n_step = 3
    state, _ = _fill(ROWS, ENVS, steps)
    batch = _sample(state, jax.random.key(1), 2048, n_step, 0.9)
    t0 = np.asarray(batch.action) // ENVS
    oldest = max(0, steps - ROWS)
    # Every window starts at a step still stored and ends at a step already written.
    assert t0.min() >= oldest
    assert t0.max() <= steps - n_step
    # Uniform over eligible starts and environments: each of them shows up.
    assert set(t0.tolist()) == set(range(oldest, steps - n_step + 1))
    assert set((np.asarray(batch.action) % ENVS).tolist()) == set(range(ENVS))


@pytest.mark.parametrize("n_step", [1, 3, 5])
def test_n_step_reward_and_discount_match_reference(n_step):
    rows, gamma = 12, 0.9
    state, history = _fill(rows, ENVS, 2 * rows, seed=n_step)
    batch = _sample(state, jax.random.key(n_step), 256, n_step, gamma)
    starts = [divmod(int(ident), ENVS) for ident in np.asarray(batch.action)]
    ref = [_reference(history, t0, env, n_step, gamma) for t0, env in starts]
    np.testing.assert_allclose(batch.reward, [r for r, _, _ in ref], rtol=1e-5)
    np.testing.assert_allclose(batch.discount, [d for _, d, _ in ref], rtol=1e-5)
    # The successor of every window that bootstraps (a terminal one has none to give).
    boot = np.asarray(batch.discount) > 0
    np.testing.assert_array_equal(
        np.asarray(batch.next_obs)[boot], np.stack([o for _, _, o in ref])[boot]
    )
    # Some of them are truncated steps, whose successor comes from the ring.
    assert np.any(np.asarray(batch.next_obs)[boot] < 0)
    np.testing.assert_array_equal(batch.obs, np.stack([history[t].obs[e] for t, e in starts]))
    # The random flags end episodes inside windows: terminals (no bootstrap) ...
    if n_step > 1:
        assert np.any(np.asarray(batch.discount) == 0.0)
        # A timeout inside the window bootstraps with a larger discount than a full window.
        assert np.any(np.asarray(batch.discount) > gamma**n_step + 1e-6)


@pytest.mark.parametrize("n_step", [1, 3])
def test_absorbing_terminal_repeats_its_reward_forever_and_timeouts_still_bootstrap(n_step):
    steps, gamma = 2 * ROWS, 0.9
    state, history = _fill(ROWS, ENVS, steps, seed=10 + n_step)
    batch = _sample(state, jax.random.key(n_step), 256, n_step, gamma, absorbing=True)
    plain = _sample(state, jax.random.key(n_step), 256, n_step, gamma)
    starts = [divmod(int(ident), ENVS) for ident in np.asarray(batch.action)]
    ref = [_reference(history, t0, env, n_step, gamma, absorbing=True) for t0, env in starts]
    np.testing.assert_allclose(batch.reward, [r for r, _, _ in ref], rtol=1e-4)
    np.testing.assert_allclose(batch.discount, [d for _, d, _ in ref], rtol=1e-5)
    # Only windows that end in a terminal change, and some do.
    ends_terminal = np.asarray(batch.discount) == 0.0
    assert ends_terminal.any() and (~ends_terminal).any()
    np.testing.assert_array_equal(
        np.asarray(batch.reward)[~ends_terminal], np.asarray(plain.reward)[~ends_terminal]
    )
    assert not np.allclose(
        np.asarray(batch.reward)[ends_terminal], np.asarray(plain.reward)[ends_terminal]
    )


def test_timeout_bootstraps_and_terminal_does_not():
    gamma = 0.5
    state = replay.init(_sample_transition(), ROWS, ENVS)
    no = np.zeros(ENVS, bool)
    # env 0: timeout at step 1 (done, not terminal); env 1: terminal at step 1; env 2: neither.
    flags = [(no, no), (np.array([True, True, False]), np.array([False, True, False])), (no, no)]
    for t, (done, terminal) in enumerate(flags):
        state = _add(state, _step(t, ENVS, done, terminal))
    batch = _sample(state, jax.random.key(0), 256, 3, gamma)
    t0 = np.asarray(batch.action) // ENVS
    env = np.asarray(batch.action) % ENVS
    assert set(t0.tolist()) == {0}
    r = np.arange(ENVS) / 100.0  # reward of step t is t + env / 100
    two = r + gamma * (1.0 + r)
    three = two + gamma**2 * (2.0 + r)
    np.testing.assert_allclose(batch.reward, np.where(env == 2, three[env], two[env]), rtol=1e-6)
    np.testing.assert_allclose(batch.discount, np.array([gamma**2, 0.0, gamma**3])[env], rtol=1e-6)


def test_jit_and_dtypes_preserved():
    jitted = jax.jit(replay.init, static_argnums=(1, 2))(_sample_transition(), ROWS, ENVS)
    assert jitted.data.obs.shape == (ROWS, ENVS, OBS_DIM)
    state, _ = _fill(ROWS, ENVS, steps=4)
    batch = _sample(state, jax.random.key(0), 8, 2, 0.99)
    assert state.data.obs.dtype == jnp.int8
    assert batch.obs.dtype == jnp.int8 and batch.next_obs.dtype == jnp.int8
    assert batch.obs.shape == (8, OBS_DIM) and batch.next_obs.shape == (8, OBS_DIM)
    assert batch.action.dtype == jnp.int32 and batch.action.shape == (8,)
    assert batch.reward.dtype == jnp.float32 and batch.discount.dtype == jnp.float32
    assert state.row.dtype == jnp.int32 and state.filled.dtype == jnp.int32


def test_init_accepts_shape_dtype_structs():
    spec = jax.eval_shape(lambda: _sample_transition(jnp.float32))
    state = replay.init(spec, 3, 2)
    assert state.data.obs.shape == (3, 2, OBS_DIM) and state.data.obs.dtype == jnp.float32


def test_bytes_per_transition_count_every_array():
    state = replay.init(_sample_transition(), 2, 2)
    # A row: 3 int8 obs + int32 action + float32 reward + 2 bools + int32 slot; the ring:
    # 2 entries of 3 int8 per column (one per row at a gap of 1); the pending 3 int8 per
    # column; 2 int32 heads; the int32 row and filled.
    total = 2 * 2 * (OBS_DIM + 4 + 4 + 2 + 4) + 3 * 2 * OBS_DIM + 2 * 4 + 2 * 4
    assert replay.nbytes(state) == total
    assert replay.bytes_per_transition(state) == total / 4
    biped = _sample_transition()._replace(
        obs=jnp.zeros((96,), jnp.int8), next_obs=jnp.zeros((96,), jnp.int8)
    )
    # The binary state at 1M transitions on 4,096 robots: 244 rows, 500-step episodes.
    big = jax.eval_shape(lambda: replay.init(biped, 244, 4096, truncation_gap=500))
    assert jax.tree.leaves(big.final)[0].shape == (1, 4096, 96)
    per = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(big)) / (244 * 4096)
    assert 96 + 14 < per < 96 + 14 + 1, "each observation once, ring and pending under a byte"


@pytest.mark.parametrize("fewer", [0, 1])
def test_a_ring_entry_outlives_every_row_that_points_to_it(fewer):
    # Truncations 4 steps apart, as close as the ring is sized for, so 11 rows hold 3 of
    # them: every stored truncated step still finds its own successor after many wraps of
    # buffer and ring, and a ring of one entry fewer would hand some of them another's.
    rows, gap, steps = 11, 4, 60
    state = replay.init(_sample_transition(), rows, 1, truncation_gap=gap)
    assert jax.tree.leaves(state.final)[0].shape[0] == 3
    state = state.replace(final=state.final[: 3 - fewer])
    for t in range(steps):
        done = np.array([t % gap == gap - 1])
        state = _add(state, _step(t, 1, done, np.zeros(1, bool)))
    batch = _sample(state, jax.random.key(0), 512, 1, 0.9)
    t0 = np.asarray(batch.action)
    truncated = t0 % gap == gap - 1
    assert truncated.any() and (~truncated).any()
    want = np.where(truncated, -(t0 % 100) - 1, (t0 + 1) % 100)
    got = np.asarray(batch.next_obs)[:, 0]
    assert np.array_equal(got, want) == (fewer == 0)


def test_init_rejects_a_truncation_gap_below_one():
    with pytest.raises(ValueError, match="truncation_gap"):
        replay.init(_sample_transition(), 4, 2, truncation_gap=0)


def test_sampling_uses_only_the_given_columns():
    # A shard holding a subset of the environments samples from exactly those columns.
    state, _ = _fill(ROWS, ENVS, steps=5)
    shard = state.replace(
        data=jax.tree.map(lambda x: x[:, 1:], state.data),
        final=state.final[:, 1:],
        pending=state.pending[1:],
        head=state.head[1:],
    )
    batch = _sample(shard, jax.random.key(3), 256, 1, 0.9)
    assert set((np.asarray(batch.action) % ENVS).tolist()) == {1, 2}


def test_init_rejects_empty():
    with pytest.raises(ValueError, match="rows"):
        replay.init(_sample_transition(), 0, 2)


def test_pack_obs_keeps_the_flags_exact_and_rounds_the_rest_to_float16():
    rng = np.random.default_rng(0)
    flags = rng.integers(-1, 2, (5, 96)).astype(np.float32)
    rest = rng.normal(0.0, 30.0, (5, 22)).astype(np.float32)
    rest[0, :2] = 3.0e38, -1.0e6  # beyond float16: clipped, never stored as inf
    packed = replay.pack_obs(jnp.asarray(np.concatenate([flags, rest], 1)), 96)
    assert packed.flags.dtype == jnp.int8 and packed.flags.shape == (5, 96)
    assert packed.rest.dtype == jnp.float16 and packed.rest.shape == (5, 22)
    out = np.asarray(replay.unpack_obs(packed))
    assert out.dtype == np.float32 and out.shape == (5, 118)
    np.testing.assert_array_equal(out[:, :96], flags)
    assert out[0, 96] == replay.FLOAT16_MAX and out[0, 97] == -replay.FLOAT16_MAX
    np.testing.assert_allclose(out[1:, 96:], rest[1:], rtol=2.0**-11, atol=0)
    assert np.any(out[1:, 96:] != rest[1:]), "the rest is rounded, not stored exactly"


def test_writing_a_compact_row_converts_no_whole_buffer():
    """XLA:CPU writes a bfloat16 row by converting the whole buffer to float32 and back
    (thousands of times slower, session 15); the compact buffer's compiled ``add`` must
    update its leaves in their own dtypes."""
    obs = replay.pack_obs(jnp.zeros((8, 118), jnp.float32), 96)
    one = jax.tree.map(lambda x: x[0], obs)
    state = replay.init(_sample_transition()._replace(obs=one, next_obs=one), 4096, 8)
    row = _step(0, 8, np.zeros(8, bool), np.zeros(8, bool))._replace(obs=obs, next_obs=obs)
    hlo = jax.jit(replay.add, donate_argnums=0).lower(state, row).compile().as_text()
    converts = [line for line in hlo.splitlines() if "convert(" in line]
    assert not [c for c in converts if "[4096,8," in c], converts


def test_a_compact_observation_is_stored_and_sampled_as_a_pytree():
    obs = replay.pack_obs(jnp.zeros((118,), jnp.float32), 96)
    example = _sample_transition()._replace(obs=obs, next_obs=obs)
    state = replay.init(example, ROWS, ENVS)
    # A row: 96 int8 flags + 22 float16 values once, against 118 * 4 as float32, and the
    # action, reward, flags and slot; the ring and pending keep ROWS + 1 more observations a
    # column (a gap of 1: any step may be truncated).
    total = ROWS * ENVS * (96 + 2 * 22 + 14) + (ROWS + 1) * ENVS * 140 + ENVS * 4 + 8
    assert replay.nbytes(state) == total
    for t in range(4):
        value = jnp.full((ENVS, 118), float(t), jnp.float32)
        step = _step(t, ENVS, np.zeros(ENVS, bool), np.zeros(ENVS, bool))
        state = _add(
            state,
            step._replace(
                obs=replay.pack_obs(value, 96), next_obs=replay.pack_obs(value + 1.0, 96)
            ),
        )
    batch = _sample(state, jax.random.PRNGKey(1), 16, 2, 0.9)
    obs, nxt = replay.unpack_obs(batch.obs), replay.unpack_obs(batch.next_obs)
    assert obs.shape == nxt.shape == (16, 118)
    # Each window of 2 steps starts at step t and bootstraps from step t+1's next_obs = t+2.
    np.testing.assert_array_equal(np.asarray(nxt), np.asarray(obs) + 2.0)
