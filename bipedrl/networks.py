"""The Q-network and the arithmetic of its two heads.

``flat`` outputs one value per joint action, ``(B, 3**motors)``. ``factored`` (DecQN /
action branching) outputs three values per motor, ``(B, motors, 3)`` for the directions
-1, 0, +1, and values a joint action as the mean over motors of its per-motor values, so the
greedy joint action is the per-motor argmax and the output grows linearly in the motors.

Loss, acting and evaluation all go through :func:`action_values`, :func:`greedy`,
:func:`value_of` and :func:`max_value`, so the two heads cannot drift apart.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from bipedrl import _validate, actions

#: Names of the output heads.
HEADS: tuple[str, ...] = ("flat", "factored")


class QNetwork(nn.Module):
    """A ReLU MLP from observations to action values.

    Attributes:
        head: ``flat`` or ``factored``.
        num_actions: joint actions (``3**motors``); the width of the flat head.
        motors: motors, the rows of the factored head; unused (may be 0) by the flat head.
        hidden: widths of the hidden layers.
        layer_norm: apply layer normalisation before each hidden ReLU.
    """

    head: str
    num_actions: int
    motors: int = 0
    hidden: tuple[int, ...] = (250, 250)
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        """Action values.

        Args:
            obs: observations, shape ``(B, D)``, any numeric dtype (cast to float32).

        Returns:
            flat: ``(B, num_actions)``; factored: ``(B, motors, 3)``.
        """
        _validate.choice("dqn.head", self.head, HEADS)
        x = obs.astype(jnp.float32)
        for width in self.hidden:
            x = nn.Dense(width)(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
        if self.head == "flat":
            return nn.Dense(self.num_actions)(x)
        if self.motors < 1:
            raise ValueError(f"motors={self.motors} must be >= 1 for the factored head")
        return nn.Dense(self.motors * 3)(x).reshape(*x.shape[:-1], self.motors, 3)


def action_values(out: jax.Array, head: str) -> jax.Array:
    """Joint-action values of a network output.

    Args:
        out: flat ``(B, A)`` or factored ``(B, M, 3)``.
        head: ``flat`` or ``factored``.

    Returns:
        ``(B, A)``, column ``a`` the value of joint action ``a`` (``A = 3**M`` for factored,
        in :func:`bipedrl.actions.decode` order).
    """
    _validate.choice("head", head, HEADS)
    if head == "flat":
        return out
    motors = out.shape[-2]
    digits = actions.decode(jnp.arange(actions.num_actions(motors)), motors) + 1  # (A, M)
    # One gather per motor keeps memory at (B, A) rather than (B, A, M).
    total = sum(jnp.take(out[..., m, :], digits[:, m], axis=-1) for m in range(motors))
    return total / motors


def greedy(out: jax.Array, head: str) -> jax.Array:
    """Greedy joint actions, int32 ``(B,)``; factored: the per-motor argmax combined."""
    _validate.choice("head", head, HEADS)
    if head == "flat":
        return jnp.argmax(out, axis=-1).astype(jnp.int32)
    digits = jnp.argmax(out, axis=-1).astype(jnp.int32)  # (B, M)
    powers = 3 ** jnp.arange(out.shape[-2], dtype=jnp.int32)
    return (digits * powers).sum(axis=-1)


def value_of(out: jax.Array, action: jax.Array, head: str) -> jax.Array:
    """Values of given joint actions.

    Args:
        out: flat ``(B, A)`` or factored ``(B, M, 3)``.
        action: joint-action indices, int ``(B,)``.
        head: ``flat`` or ``factored``.

    Returns:
        ``(B,)`` float32.
    """
    _validate.choice("head", head, HEADS)
    if head == "flat":
        return jnp.take_along_axis(out, action[..., None].astype(jnp.int32), axis=-1)[..., 0]
    digits = actions.decode(action, out.shape[-2]) + 1  # (B, M)
    per_motor = jnp.take_along_axis(out, digits[..., None], axis=-1)[..., 0]
    return per_motor.mean(axis=-1)


def max_value(out: jax.Array, head: str) -> jax.Array:
    """The greedy action's value, ``(B,)`` float32."""
    _validate.choice("head", head, HEADS)
    if head == "flat":
        return out.max(axis=-1)
    return out.max(axis=-1).mean(axis=-1)
