"""Tests of the Q-network heads, the TD loss, the learner and the epsilon schedule."""

from __future__ import annotations

import dataclasses
import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedrl import actions, dqn, networks, replay
from bipedrl.config import DQNConfig

MOTORS = 2
NUM_ACTIONS = 3**MOTORS
OBS_DIM = 5
BATCH = 16


def _np_joint(out: np.ndarray, head: str) -> np.ndarray:
    """Reference joint values: factored is the mean over motors of each motor's choice."""
    if head == "flat":
        return out
    joint = np.zeros((out.shape[0], NUM_ACTIONS))
    for a in range(NUM_ACTIONS):
        digits = [(a // 3**m) % 3 for m in range(MOTORS)]
        joint[:, a] = np.mean([out[:, m, d] for m, d in enumerate(digits)], axis=0)
    return joint


def _np_td_loss(q_tm1, a_tm1, r_t, d_t, q_t, q_sel, head, double_q, loss, delta):
    j_tm1, j_t, j_sel = (_np_joint(np.asarray(x, np.float64), head) for x in (q_tm1, q_t, q_sel))
    a_t = np.argmax(j_sel if double_q else j_t, axis=1)
    target = r_t + d_t * j_t[np.arange(len(a_t)), a_t]
    td = target - j_tm1[np.arange(len(a_tm1)), a_tm1]
    if loss == "mse":
        per = 0.5 * td**2
    else:
        per = np.where(np.abs(td) <= delta, 0.5 * td**2, delta * (np.abs(td) - 0.5 * delta))
    return per.mean(), j_tm1[np.arange(len(a_tm1)), a_tm1].mean(), np.abs(td).mean()


def _outputs(head: str, seed: int = 0):
    rng = np.random.default_rng(seed)
    shape = (BATCH, NUM_ACTIONS) if head == "flat" else (BATCH, MOTORS, 3)
    q_tm1, q_t, q_sel = (rng.normal(size=shape).astype(np.float32) * 3 for _ in range(3))
    a_tm1 = rng.integers(0, NUM_ACTIONS, BATCH).astype(np.int32)
    r_t = rng.normal(size=BATCH).astype(np.float32)
    d_t = (rng.random(BATCH) < 0.8) * 0.9
    return q_tm1, a_tm1, r_t, d_t.astype(np.float32), q_t, q_sel


@pytest.mark.parametrize(
    ("head", "double_q", "loss"),
    list(itertools.product(networks.HEADS, (False, True), ("huber", "mse"))),
)
def test_td_loss_matches_numpy(head, double_q, loss):
    q_tm1, a_tm1, r_t, d_t, q_t, q_sel = _outputs(head)
    value, aux = dqn.td_loss(
        q_tm1, a_tm1, r_t, d_t, q_t, q_sel, head=head, double_q=double_q, loss=loss, huber_delta=0.7
    )
    expected, q_mean, td_abs = _np_td_loss(
        q_tm1, a_tm1, r_t, d_t, q_t, q_sel, head, double_q, loss, 0.7
    )
    np.testing.assert_allclose(value, expected, rtol=1e-5)
    np.testing.assert_allclose(aux["q_mean"], q_mean, rtol=1e-5)
    np.testing.assert_allclose(aux["td_abs_mean"], td_abs, rtol=1e-5)


def test_double_q_changes_the_target():
    args = _outputs("flat", seed=3)
    plain, _ = dqn.td_loss(*args, head="flat", double_q=False)
    double, _ = dqn.td_loss(*args, head="flat", double_q=True)
    assert not np.isclose(plain, double)


def test_td_loss_gradient_stops_at_the_target():
    q_tm1, a_tm1, r_t, d_t, q_t, q_sel = _outputs("flat")
    grad_t = jax.grad(
        lambda q: dqn.td_loss(q_tm1, a_tm1, r_t, d_t, q, q_sel, head="flat", double_q=True)[0]
    )(q_t)
    assert not np.any(grad_t)


@pytest.mark.parametrize("head", networks.HEADS)
def test_head_functions_agree(head):
    out = _outputs(head, seed=5)[0]
    joint = networks.action_values(jnp.asarray(out), head)
    np.testing.assert_allclose(joint, _np_joint(out, head), rtol=1e-5, atol=1e-6)
    greedy = networks.greedy(out, head)
    assert greedy.dtype == jnp.int32
    np.testing.assert_array_equal(greedy, np.argmax(joint, axis=1))
    np.testing.assert_allclose(networks.max_value(out, head), joint.max(axis=1), rtol=1e-5)
    a = jnp.arange(BATCH, dtype=jnp.int32) % NUM_ACTIONS
    np.testing.assert_allclose(
        networks.value_of(out, a, head), joint[np.arange(BATCH), a], rtol=1e-5
    )


def test_factored_joint_values_follow_action_decode():
    out = jnp.zeros((1, MOTORS, 3)).at[0, 1, 2].set(1.0)  # motor 1 prefers +1
    best = int(networks.greedy(out, "factored")[0])
    np.testing.assert_array_equal(actions.decode(best, MOTORS), [-1, 1])
    assert actions.encode([-1, 1]) == best


def test_network_output_shapes():
    obs = jax.ShapeDtypeStruct((3, OBS_DIM), jnp.int8)
    flat = networks.QNetwork(head="flat", num_actions=NUM_ACTIONS, hidden=(8,))
    factored = networks.QNetwork(head="factored", num_actions=NUM_ACTIONS, motors=MOTORS)
    key = jax.random.key(0)
    for net, shape in ((flat, (3, NUM_ACTIONS)), (factored, (3, MOTORS, 3))):
        params = jax.eval_shape(net.init, key, obs)
        assert jax.eval_shape(net.apply, params, obs).shape == shape
    hidden = jax.eval_shape(factored.init, key, obs)["params"]["Dense_0"]["kernel"]
    assert hidden.shape == (OBS_DIM, 250)
    with pytest.raises(ValueError, match=r"dqn\.head"):
        jax.eval_shape(networks.QNetwork(head="tree", num_actions=3).init, key, obs)


@pytest.mark.parametrize(
    ("transitions", "expected"),
    [(0, 1.0), (49_999, 1.0), (50_000, 0.8), (50_500, 0.5), (51_000, 0.2), (10**9, 0.2)],
)
def test_epsilon_schedule(transitions, expected):
    cfg = DQNConfig(
        random_steps=50_000, epsilon_start=0.8, epsilon_end=0.2, epsilon_decay_steps=1000
    )
    np.testing.assert_allclose(dqn.epsilon(cfg, transitions), expected, rtol=1e-6)
    jitted = jax.jit(functools.partial(dqn.epsilon, cfg))
    np.testing.assert_allclose(
        jitted(jnp.int32(transitions % 2**31)), dqn.epsilon(cfg, transitions % 2**31)
    )


def test_epsilon_without_decay_jumps_to_end():
    cfg = DQNConfig(random_steps=10, epsilon_end=0.1, epsilon_decay_steps=0)
    np.testing.assert_allclose([dqn.epsilon(cfg, 9), dqn.epsilon(cfg, 10)], [1.0, 0.1], rtol=1e-6)


def test_factored_head_needs_a_full_action_set():
    with pytest.raises(ValueError, match=r"dqn\.head"):
        dqn.make_learner(DQNConfig(head="factored"), num_actions=10, motors=2)


#: Two learner configs cover both heads, both target updates and clipping, so the tests
#: compile only two update functions.
CONFIGS = {
    "flat": DQNConfig(
        hidden=(32,), learning_rate=1e-2, head="flat", target_update="hard", target_period=3
    ),
    "factored": DQNConfig(
        hidden=(32,),
        learning_rate=1e-2,
        head="factored",
        target_update="polyak",
        tau=0.25,
        max_grad_norm=10.0,
    ),
}


def _batch(seed: int = 0, discount: float = 0.9) -> replay.Batch:
    rng = np.random.default_rng(seed)
    obs = rng.integers(-1, 2, (BATCH, OBS_DIM)).astype(np.int8)
    return replay.Batch(
        obs=jnp.asarray(obs),
        action=jnp.asarray(rng.integers(0, NUM_ACTIONS, BATCH), jnp.int32),
        reward=jnp.asarray(rng.normal(size=BATCH), jnp.float32),
        discount=jnp.full((BATCH,), discount, jnp.float32),
        next_obs=jnp.asarray(np.roll(obs, 1, axis=0)),
    )


@functools.cache
def _learner(head: str) -> tuple[dqn.DQNState, dict]:
    """The initial state and jitted functions of ``CONFIGS[head]``, built once."""
    learner = dqn.make_learner(CONFIGS[head], NUM_ACTIONS, MOTORS)
    state = jax.jit(learner.init)(jax.random.key(0), _batch().obs)

    @jax.jit
    def policy(params, obs, key, epsilon):
        return (
            learner.act(params, obs, key, epsilon),
            learner.greedy(params, obs),
            learner.q_values(params, obs),
        )

    return state, {"update": jax.jit(learner.update), "policy": policy}


@pytest.mark.parametrize("head", networks.HEADS)
def test_update_lowers_the_loss_on_a_fixed_batch(head):
    state, fns = _learner(head)
    batch = _batch(discount=0.0)  # a fixed regression target, whatever the target network does
    _, first = fns["update"](state, batch)
    for _ in range(30):
        state, metrics = fns["update"](state, batch)
    assert int(state.updates) == 30
    assert float(metrics["loss"]) < 0.5 * float(first["loss"])
    assert set(metrics) == {"loss", "q_mean", "td_abs_mean", "grad_norm"}
    assert all(np.isfinite(float(v)) for v in metrics.values())


def test_init_sets_target_to_online():
    state, _ = _learner("flat")
    jax.tree.map(np.testing.assert_array_equal, state.params.target, state.params.online)
    assert int(state.updates) == 0


def test_fresh_state_can_be_donated():
    # The trainer donates its state into each chunk; online and target must not share buffers.
    # Called eagerly, as the trainer may: a jitted init returns distinct buffers anyway.
    learner = dqn.make_learner(CONFIGS["flat"], NUM_ACTIONS, MOTORS)
    state = learner.init(jax.random.key(1), _batch().obs)
    bumped = jax.jit(lambda s: s.replace(updates=s.updates + 1), donate_argnums=0)(state)
    assert int(bumped.updates) == 1


def test_hard_target_copies_every_period():
    state, fns = _learner("flat")
    batch = _batch()
    expected = state.params.online
    for step in range(1, 8):
        state, _ = fns["update"](state, batch)
        if step % 3 == 0:
            expected = state.params.online
        jax.tree.map(np.testing.assert_array_equal, state.params.target, expected)
    # Between copies the online network has moved on.
    assert not np.array_equal(
        jax.tree.leaves(state.params.online)[0], jax.tree.leaves(state.params.target)[0]
    )


def test_polyak_target_moves_by_tau():
    state, fns = _learner("factored")
    old_target = state.params.target
    state, _ = fns["update"](state, _batch())
    jax.tree.map(
        lambda t, o, old: np.testing.assert_allclose(
            t, 0.25 * o + 0.75 * old, rtol=1e-5, atol=1e-7
        ),
        state.params.target,
        state.params.online,
        old_target,
    )


def test_margin_loss_is_how_far_a_rival_comes_past_the_gap():
    q = jnp.array([[3.0, 1.0, 0.5], [1.0, 2.5, 2.0], [0.0, 0.2, 0.0]])
    expert = jnp.array([0, 1, 0])
    # Row 0: the expert leads by 2 >= gap, no loss. Row 1: the rival at 2.0 comes 0.5 past
    # the margin (2.0 + 1 - 2.5). Row 2: the rival at 0.2 comes 1.2 past (0.2 + 1 - 0).
    assert float(dqn.margin_loss(q, expert, 1.0)) == pytest.approx((0 + 0.5 + 1.2) / 3)
    assert float(dqn.margin_loss(q, expert, 0.1)) == pytest.approx((0 + 0 + 0.3) / 3)


@pytest.mark.parametrize("head", networks.HEADS)
def test_the_margin_loss_makes_the_greedy_actions_the_teachers(head):
    """With ``teacher_margin`` an update given a teacher's actions pulls the online greedy
    actions to them on the batch; without them, or at weight 0, no margin."""
    base = dataclasses.replace(CONFIGS[head], teacher_margin=10.0, teacher_gap=0.5)
    learner = dqn.make_learner(base, NUM_ACTIONS, MOTORS)
    state = jax.jit(learner.init)(jax.random.key(0), _batch().obs)
    teacher = jax.jit(learner.init)(jax.random.key(7), _batch().obs).params.online
    update = jax.jit(learner.update)
    batch = _batch(discount=0.0)
    taught = jax.jit(learner.greedy)(teacher, batch.obs)  # its joint actions, (B,)
    _, first = update(state, batch, taught)
    assert set(first) == {
        "loss",
        "q_mean",
        "td_abs_mean",
        "grad_norm",
        "margin_loss",
        "teacher_agreement",
    }
    assert float(first["teacher_agreement"]) < 0.5 and float(first["margin_loss"]) > 0
    for _ in range(60):
        state, metrics = update(state, batch, taught)
    assert float(metrics["teacher_agreement"]) == 1.0
    assert float(metrics["margin_loss"]) < 0.1 * float(first["margin_loss"])
    # No teacher given: the plain TD update, whatever the weight.
    assert "margin_loss" not in update(state, batch)[1]
    off = dqn.make_learner(dataclasses.replace(base, teacher_margin=0.0), NUM_ACTIONS, MOTORS)
    assert "margin_loss" not in jax.jit(off.update)(state, batch, taught)[1]


@pytest.mark.parametrize("head", networks.HEADS)
def test_act_greedy_and_q_values(head):
    state, fns = _learner(head)
    params = state.params.online
    obs = jnp.asarray(np.random.default_rng(1).integers(-1, 2, (256, OBS_DIM)), jnp.int8)
    greedy_acts, greedy, q = fns["policy"](params, obs, jax.random.key(2), 0.0)
    assert q.shape == (256, NUM_ACTIONS)
    assert greedy.dtype == jnp.int32 and greedy_acts.dtype == jnp.int32
    np.testing.assert_array_equal(greedy, jnp.argmax(q, axis=1))
    np.testing.assert_array_equal(greedy_acts, greedy)
    explored = fns["policy"](params, obs, jax.random.key(2), 1.0)[0]
    assert set(np.asarray(explored).tolist()) == set(range(NUM_ACTIONS))
    # Different keys explore differently.
    assert not np.array_equal(explored, fns["policy"](params, obs, jax.random.key(3), 1.0)[0])
