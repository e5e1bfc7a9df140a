"""The paper's reward as named, pure, jittable terms, and the episode's end predicates.

Every term is already divided by the weights' ``scale``, so the shaped score
``time + goal + angle + feet`` lies in ``[-1, 1]`` (checked when the weights are built), and a
terminal step's reward is exactly ``+1`` (goal) or ``-1`` (fall or timeout).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from bipedrl.env_config import RewardWeights

#: Reward-term names, the same in config (``env.weights``), code and metrics.
TERMS = ("time", "goal", "angle", "feet")
#: Below this side separation of the soles the feet count as closed together, metres.
FEET_CLOSED_M = 0.06
#: The goal term's denominator never drops below this, metres, so goals at the start position
#: (balance, turn) reward staying within it.
GOAL_SCALE_MIN_M = 0.25


class Inputs(NamedTuple):
    """What the reward is computed from (one robot; leading axes allowed).

    Attributes:
        steps: actions taken this episode, after this step.
        dist_m: distance to the goal, metres.
        start_dist_m: distance to the goal at the start of the episode, metres.
        heading_err_deg: unsigned error to the goal's heading, degrees in [0, 180].
        feet_sep_m: side separation of the soles, metres.
    """

    steps: jax.Array
    dist_m: jax.Array
    start_dist_m: jax.Array
    heading_err_deg: jax.Array
    feet_sep_m: jax.Array


def terms(x: Inputs, w: RewardWeights, episode_length: int) -> dict[str, jax.Array]:
    """The paper's shaped terms, each divided by ``w.scale``.

    * ``time``: ``w.time * (1 - steps / episode_length)``, from full at step 0 to 0 at the end.
    * ``goal``: ``w.goal * (d0 - d) / d0`` with ``d0 = max(start distance, 0.25 m)``,
      clipped to ``[-w.goal, w.goal]``.
    * ``angle``: ``w.angle * (180 - |heading error|) / 180`` (the paper's formula on the
      unsigned error, so both sides score alike).
    * ``feet``: ``w.feet`` (negative) when the soles are closer than 6 cm side to side.
    """
    steps = jnp.asarray(x.steps, jnp.float32)
    d0 = jnp.maximum(x.start_dist_m, GOAL_SCALE_MIN_M)
    progress = jnp.clip((d0 - x.dist_m) / d0, -1.0, 1.0)
    out = {
        "time": w.time * jnp.clip(1.0 - steps / episode_length, 0.0, 1.0) / w.scale,
        "goal": w.goal * progress / w.scale,
        "angle": w.angle * (180.0 - jnp.clip(x.heading_err_deg, 0.0, 180.0)) / 180.0 / w.scale,
        "feet": jnp.where(x.feet_sep_m < FEET_CLOSED_M, w.feet, 0.0) / w.scale,
    }
    return {k: v.astype(jnp.float32) for k, v in out.items()}


def score(t: dict[str, jax.Array]) -> jax.Array:
    """The shaped score: the sum of the terms, in [-1, 1]."""
    return sum(t[name] for name in TERMS)


def terminal_value(success: jax.Array, ended: jax.Array) -> jax.Array:
    """+1 on success (overrides a timeout on the same step), -1 on any other end, else 0."""
    return jnp.where(success, 1.0, jnp.where(ended, -1.0, 0.0)).astype(jnp.float32)


def reward(
    shaped: jax.Array, prev_shaped: jax.Array, success: jax.Array, ended: jax.Array, mode: str
) -> jax.Array:
    """The step's reward.

    Args:
        shaped: shaped score after this step.
        prev_shaped: shaped score before it (used by ``progress``).
        success: the goal was reached (held) at this step.
        ended: the episode ended at this step (success, fall or timeout).
        mode: ``paper`` (the shaped score) or ``progress`` (its change, clipped to [-1, 1]).

    Returns:
        The reward, in [-1, 1]; exactly +-1 on a terminal step.
    """
    base = shaped if mode == "paper" else jnp.clip(shaped - prev_shaped, -1.0, 1.0)
    return jnp.where(ended, terminal_value(success, ended), base).astype(jnp.float32)
