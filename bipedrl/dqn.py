"""The DQN learner: TD loss, update with target network, epsilon schedule and acting.

:func:`td_loss` is a pure function of explicit arrays named as in rlax (``q_tm1, a_tm1, r_t,
d_t, q_t``). :func:`make_learner` closes over the network and optimiser of a
:class:`~bipedrl.config.DQNConfig` and returns a :class:`Learner`, a NamedTuple of pure,
jittable functions over a :class:`DQNState`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct
from flax.typing import VariableDict

from bipedrl import actions, networks, replay
from bipedrl.config import DQNConfig

#: One network's variables, as ``QNetwork.init`` returns them (``{"params": {...}}``).
Params = VariableDict

#: An epsilon-greedy policy: ``(params, obs (B, D), key, epsilon) -> (B,) int32`` joint actions.
ActFn = Callable[[Params, jax.Array, jax.Array, jax.Array | float], jax.Array]


@struct.dataclass
class OnlineAndTarget:
    """The online network's variables and its slowly following target copy."""

    online: Params
    target: Params


@struct.dataclass
class DQNState:
    """Everything the learner carries between updates.

    Attributes:
        params: online and target network variables.
        opt_state: the optimiser's state for the online variables.
        updates: int32, gradient updates done.
    """

    params: OnlineAndTarget
    opt_state: optax.OptState
    updates: jax.Array


def td_loss(
    q_tm1: jax.Array,
    a_tm1: jax.Array,
    r_t: jax.Array,
    d_t: jax.Array,
    q_t: jax.Array,
    q_t_selector: jax.Array | None,
    *,
    head: str,
    double_q: bool,
    loss: str = "huber",
    huber_delta: float = 1.0,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The (double) Q-learning loss of a batch of n-step transitions.

    ``target = r_t + d_t * Q_target(s', a*)``, with ``a*`` the argmax of ``q_t`` (plain) or of
    ``q_t_selector`` (double), held fixed by ``stop_gradient``.

    Args:
        q_tm1: online output at ``obs``, flat ``(B, A)`` or factored ``(B, M, 3)``.
        a_tm1: actions taken, int ``(B,)``.
        r_t: n-step discounted rewards, ``(B,)``.
        d_t: discounts of the bootstrap value (``gamma**k``, 0 at a terminal), ``(B,)``.
        q_t: target-network output at ``next_obs``, shaped as ``q_tm1``.
        q_t_selector: online output at ``next_obs``, shaped as ``q_tm1``; used (and required)
            only with ``double_q``.
        head: ``flat`` or ``factored``.
        double_q: select the bootstrap action with ``q_t_selector``.
        loss: ``huber`` or ``mse`` (``0.5 * td**2``).
        huber_delta: where the Huber loss turns linear.

    Returns:
        The mean loss and ``{"q_mean": mean Q of the taken actions, "td_abs_mean": mean |td|}``.
    """
    if double_q and q_t_selector is None:
        raise ValueError("td_loss: double_q needs q_t_selector (online output at next_obs)")
    selector = q_t_selector if double_q else q_t
    a_t = networks.greedy(selector, head)
    target = r_t + d_t * networks.value_of(q_t, a_t, head)
    q_taken = networks.value_of(q_tm1, a_tm1, head)
    td = jax.lax.stop_gradient(target) - q_taken
    if loss == "huber":
        per_sample = optax.huber_loss(td, delta=huber_delta)
    elif loss == "mse":
        per_sample = 0.5 * td**2
    else:
        raise ValueError(f"dqn.loss={loss!r} is not allowed; choose one of: 'huber', 'mse'")
    aux = {"q_mean": q_taken.mean(), "td_abs_mean": jnp.abs(td).mean()}
    return per_sample.mean(), aux


def margin_loss(q: jax.Array, a_e: jax.Array, gap: float) -> jax.Array:
    """DQfD's large-margin loss (Hester et al., 2018) of joint-action values.

    ``mean_b [max_a (Q(s, a) + gap * (a != a_e)) - Q(s, a_e)]``: zero for a row whose
    expert action ``a_e`` leads every other action by at least ``gap``, otherwise how far
    the best rival comes past that margin.

    Args:
        q: joint-action values, ``(B, A)``.
        a_e: the expert's (teacher's) joint actions, int ``(B,)``.
        gap: the margin, in the values' units (``> 0``).

    Returns:
        The mean loss, a scalar.
    """
    rivals = q + gap * (jnp.arange(q.shape[-1]) != a_e[:, None])
    q_e = jnp.take_along_axis(q, a_e[:, None], axis=-1)[:, 0]
    return (jnp.max(rivals, axis=-1) - q_e).mean()


def epsilon(cfg: DQNConfig, transitions: jax.Array | int) -> jax.Array:
    """Exploration rate after ``transitions`` transitions; jittable.

    1 for the first ``random_steps`` transitions, then linear from ``epsilon_start`` to
    ``epsilon_end`` over ``epsilon_decay_steps`` transitions, then ``epsilon_end``.

    Args:
        cfg: the learner's config (static).
        transitions: transitions collected so far, a Python or traced integer.

    Returns:
        float32 scalar in ``[0, 1]``.
    """
    t = jnp.asarray(transitions, jnp.float32) - cfg.random_steps
    if cfg.epsilon_decay_steps:
        frac = jnp.clip(t / cfg.epsilon_decay_steps, 0.0, 1.0)
    else:
        frac = jnp.float32(1.0)
    decayed = cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)
    return jnp.where(t < 0, 1.0, decayed).astype(jnp.float32)


def explore(
    greedy_actions: jax.Array, key: jax.Array, epsilon: jax.Array | float, num_actions: int
) -> jax.Array:
    """Epsilon-greedy: each greedy action replaced, with probability ``epsilon``, by a
    uniformly random joint action.

    Args:
        greedy_actions: ``(B,)`` integer joint actions.
        key: PRNG key.
        epsilon: the random-action rate in ``[0, 1]``, a float or traced scalar.
        num_actions: joint actions to draw from (``3**motors``).

    Returns:
        ``(B,)`` int32 joint actions.
    """
    key_explore, key_action = jax.random.split(key)
    batch_size = greedy_actions.shape[0]
    take_random = jax.random.uniform(key_explore, (batch_size,)) < epsilon
    random_action = jax.random.randint(key_action, (batch_size,), 0, num_actions)
    return jnp.where(take_random, random_action, greedy_actions).astype(jnp.int32)


class Learner(NamedTuple):
    """Pure functions of one DQN learner, all jittable.

    ``params`` below means one network's variables, e.g. ``state.params.online`` (or a
    teacher's best parameters); observations of integer dtype are cast to float32.

    Attributes:
        init: ``(key, obs_example (B, D)) -> DQNState``, target equal to online.
        update: ``(state, batch: replay.Batch, taught=None) -> (state, metrics)``, one
            gradient step and target update; ``taught`` is a teacher's joint actions on
            ``batch.obs``, int ``(B,)``, by whatever rule the teacher acts (the training loop
            passes :func:`bipedrl.training.teacher_actions`). Metrics are float32 scalars
            ``loss``, ``q_mean``, ``td_abs_mean``, ``grad_norm``, and with ``taught`` and
            ``teacher_margin > 0`` also ``margin_loss`` and ``teacher_agreement`` (the share
            of the batch on which the online greedy action is the teacher's).
        act: ``(params, obs (B, D), key, epsilon) -> (B,) int32``, epsilon-greedy
            (:func:`explore`): with probability ``epsilon`` a uniformly random joint action.
        greedy: ``(params, obs (B, D)) -> (B,) int32``.
        q_values: ``(params, obs (B, D)) -> (B, num_actions)`` joint-action values.
        axis_name: the mapped axis ``update`` averages its gradients over, or ``None``.
    """

    init: Callable[[jax.Array, jax.Array], DQNState]
    update: Callable[..., tuple[DQNState, dict[str, jax.Array]]]
    act: ActFn
    greedy: Callable[[Params, jax.Array], jax.Array]
    q_values: Callable[[Params, jax.Array], jax.Array]
    axis_name: str | None = None


def make_learner(
    cfg: DQNConfig, num_actions: int, motors: int, axis_name: str | None = None
) -> Learner:
    """Build the learner of ``cfg`` for a robot.

    Args:
        cfg: network, loss, optimiser and target-update settings.
        num_actions: joint actions (``3**motors``).
        motors: the robot's motors.
        axis_name: a mapped mesh axis (inside :func:`jax.shard_map`) over which ``update``
            averages the gradients and loss metrics of each device's own minibatch, so that
            every device applies the same step; ``None`` outside a mapped context.

    Returns:
        The :class:`Learner`.

    Raises:
        ValueError: the factored head with ``num_actions != 3**motors``.
    """
    if cfg.head == "factored" and num_actions != actions.num_actions(motors):
        raise ValueError(
            f"dqn.head='factored' needs num_actions == 3**motors; got num_actions={num_actions}, "
            f"motors={motors}"
        )
    network = networks.QNetwork(
        head=cfg.head,
        num_actions=num_actions,
        motors=motors,
        hidden=cfg.hidden,
        layer_norm=cfg.layer_norm,
    )
    adam = optax.adam(cfg.learning_rate, eps=cfg.adam_eps)
    optimiser = (
        optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam)
        if cfg.max_grad_norm > 0
        else adam
    )

    def apply(params: Params, obs: jax.Array) -> jax.Array:
        return network.apply(params, obs.astype(jnp.float32))

    def init(key: jax.Array, obs_example: jax.Array) -> DQNState:
        online = network.init(key, obs_example.astype(jnp.float32))
        return DQNState(
            # A copy, not an alias: the trainer donates the state, and one buffer may not be
            # donated twice.
            params=OnlineAndTarget(online=online, target=jax.tree.map(jnp.copy, online)),
            opt_state=optimiser.init(online),
            updates=jnp.int32(0),
        )

    def loss_fn(
        online: Params, target: Params, batch: replay.Batch, taught: jax.Array | None
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        batch_size = batch.obs.shape[0]
        if cfg.double_q:
            # One online pass over obs and next_obs; only the q_tm1 half carries gradient
            # (the selector enters through an argmax).
            both = apply(online, jnp.concatenate([batch.obs, batch.next_obs]))
            q_tm1, q_t_selector = both[:batch_size], both[batch_size:]
        else:
            q_tm1, q_t_selector = apply(online, batch.obs), None
        q_t = apply(target, batch.next_obs)
        loss, aux = td_loss(
            q_tm1,
            batch.action,
            batch.reward,
            batch.discount,
            q_t,
            q_t_selector,
            head=cfg.head,
            double_q=cfg.double_q,
            loss=cfg.loss,
            huber_delta=cfg.huber_delta,
        )
        if taught is None or cfg.teacher_margin == 0:
            return loss, aux
        q_joint = networks.action_values(q_tm1, cfg.head)
        margin = margin_loss(q_joint, taught, cfg.teacher_gap)
        agree = (networks.greedy(q_tm1, cfg.head) == taught).mean()
        aux = {**aux, "margin_loss": margin, "teacher_agreement": agree}
        return loss + cfg.teacher_margin * margin, aux

    def update(
        state: DQNState, batch: replay.Batch, taught: jax.Array | None = None
    ) -> tuple[DQNState, dict[str, jax.Array]]:
        online, target = state.params.online, state.params.target
        (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            online, target, batch, taught
        )
        if axis_name is not None:
            loss, aux, grads = jax.lax.pmean((loss, aux, grads), axis_name)
        steps, opt_state = optimiser.update(grads, state.opt_state, online)
        online = optax.apply_updates(online, steps)
        updates = state.updates + 1
        if cfg.target_update == "hard":
            copy = updates % cfg.target_period == 0
            target = jax.tree.map(lambda o, t: jnp.where(copy, o, t), online, target)
        else:
            target = optax.incremental_update(online, target, cfg.tau)
        metrics = {"loss": loss, "grad_norm": optax.tree.norm(grads), **aux}
        new_state = DQNState(
            params=OnlineAndTarget(online=online, target=target),
            opt_state=opt_state,
            updates=updates,
        )
        return new_state, metrics

    def greedy(params: Params, obs: jax.Array) -> jax.Array:
        return networks.greedy(apply(params, obs), cfg.head)

    def act(
        params: Params, obs: jax.Array, key: jax.Array, epsilon: jax.Array | float
    ) -> jax.Array:
        return explore(greedy(params, obs), key, epsilon, num_actions)

    def q_values(params: Params, obs: jax.Array) -> jax.Array:
        return networks.action_values(apply(params, obs), cfg.head)

    return Learner(
        init=init, update=update, act=act, greedy=greedy, q_values=q_values, axis_name=axis_name
    )
