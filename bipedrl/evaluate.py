"""The paper's evaluation function: batched greedy episodes -> score, success, falls, energy, Q.

The paper's normalised score is the reward of each episode's last step averaged over
episodes; with terminal rewards of +1 (goal) and -1 (fall or timeout) it runs from -1 to 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import Env
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from bipedrl.batching import cpu_limit, vmap_envs
from bipedrl.distributed import AXIS
from bipedrl.dqn import Params

Evaluator = Callable[[Params, jax.Array], dict[str, jax.Array]]
#: ``(params, obs (B, D)) -> (B, num_actions)`` joint-action values, e.g. ``Learner.q_values``.
QFunction = Callable[[Params, jax.Array], jax.Array]


def num_goals(env: Env) -> int:
    """Goals of the environment's task (1 for environments without goals)."""
    return int(getattr(env, "num_goals", 1))


def wilson_interval(rate: float, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a proportion ``rate`` observed over ``n`` trials.

    ``z`` = 1.96 gives the 95 % interval. It stays inside [0, 1] and is not empty at rates of
    0 or 1 (0 falls in 100 episodes: up to 3.7 %), where the normal approximation fails.
    """
    if n <= 0:
        raise ValueError(f"n={n}: a proportion needs at least one trial")
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"rate={rate}: a proportion lies in [0, 1]")
    z2 = z * z
    centre = (rate + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def make_evaluator(
    env: Env, q_values: QFunction, episodes_per_goal: int, mesh: Mesh | None = None
) -> Evaluator:
    """A jittable ``evaluate(params, key) -> metrics`` over ``episodes_per_goal`` per goal.

    Every goal of the task gets the same number of episodes (``env.reset_with_goal`` where the
    environment has it); all episodes run in one batch until each is done or
    ``env.episode_length`` actions have passed. With a ``mesh`` whose size divides the number
    of episodes, the episodes are split over its devices (XLA partitions the batch); otherwise
    every device runs them all.

    Returns metrics (scalars unless noted): ``score``, ``success_rate``, ``fall_rate``,
    ``timeout_rate``, ``mean_steps_to_goal`` (over successful episodes; 0 when none),
    ``mean_steps_to_fall`` (actions before the fall, over the episodes that fell; 0 when none),
    ``fall_after_goal_rate`` (the episodes that fell after standing stable on the goal for at
    least one action, where the environment reports ``on_goal``; a part of ``fall_rate``),
    ``energy_per_episode_j``, ``distance_m`` (mean straight-line travel of the torso, where
    the environment reports it), ``q_mean`` (mean greedy Q of the actions taken),
    ``episodes``, and ``success_by_goal`` ``(G,)``.
    """
    goals = num_goals(env)
    n = goals * episodes_per_goal
    goal_index = jnp.repeat(jnp.arange(goals, dtype=jnp.int32), episodes_per_goal)
    horizon = int(env.episode_length)
    limit = cpu_limit(env)
    step = vmap_envs(env.step, limit)
    if hasattr(env, "reset_with_goal"):
        reset = vmap_envs(env.reset_with_goal, limit)
    else:
        reset = vmap_envs(lambda k, _: env.reset(k), limit)
    zeros = jnp.zeros((n,), jnp.float32)
    split = mesh is not None and n % mesh.size == 0

    def evaluate(params: Params, key: jax.Array) -> dict[str, jax.Array]:
        state = reset(jax.random.split(key, n), goal_index)
        if split:
            state = jax.lax.with_sharding_constraint(
                state, NamedSharding(mesh, PartitionSpec(AXIS))
            )
        start = _torso_xy(state)
        init = {
            "state": state,
            "active": jnp.ones((n,), bool),
            "t": jnp.int32(0),
            "steps": zeros,
            "final": zeros,
            "success": zeros,
            "fall": zeros,
            "timeout": zeros,
            "energy": zeros,
            "q_sum": zeros,
            "reached": zeros,
            "end_xy": start,
        }

        def cond(c: dict) -> jax.Array:
            return (c["t"] < horizon) & jnp.any(c["active"])

        def body(c: dict) -> dict:
            s, active = c["state"], c["active"]
            q = q_values(params, s.obs)
            a = jnp.argmax(q, axis=-1).astype(jnp.int32)
            q_taken = jnp.take_along_axis(q, a[:, None], axis=-1)[:, 0]
            nxt = step(s, a)
            ended = active & (nxt.done > 0)
            live = active.astype(jnp.float32)
            metric = lambda name: nxt.metrics.get(name, zeros)  # noqa: E731
            xy = _torso_xy(nxt)
            return {
                "state": nxt,
                "active": active & ~ended,
                "t": c["t"] + 1,
                "steps": c["steps"] + live,
                "final": jnp.where(ended, nxt.reward, c["final"]),
                "success": jnp.where(ended, metric("success"), c["success"]),
                "fall": jnp.where(ended, metric("fall"), c["fall"]),
                "timeout": jnp.where(ended, metric("timeout"), c["timeout"]),
                "energy": c["energy"] + live * metric("energy_j"),
                "q_sum": c["q_sum"] + live * q_taken,
                "reached": jnp.maximum(c["reached"], live * metric("on_goal")),
                "end_xy": jnp.where(active[:, None], xy, c["end_xy"]),
            }

        c = jax.lax.while_loop(cond, body, init)
        success = c["success"]
        wins = jnp.sum(success)
        by_goal = jax.ops.segment_sum(success, goal_index, goals) / episodes_per_goal
        return {
            "score": jnp.mean(c["final"]),
            "success_rate": jnp.mean(success),
            "fall_rate": jnp.mean(c["fall"]),
            "timeout_rate": jnp.mean(c["timeout"] + c["active"]),
            "mean_steps_to_goal": jnp.sum(c["steps"] * success) / jnp.maximum(wins, 1.0),
            "mean_steps_to_fall": jnp.sum(c["steps"] * c["fall"])
            / jnp.maximum(jnp.sum(c["fall"]), 1.0),
            "fall_after_goal_rate": jnp.mean(c["fall"] * c["reached"]),
            "energy_per_episode_j": jnp.mean(c["energy"]),
            "distance_m": jnp.mean(jnp.linalg.norm(c["end_xy"] - start, axis=-1)),
            "q_mean": jnp.sum(c["q_sum"]) / jnp.maximum(jnp.sum(c["steps"]), 1.0),
            "episodes": jnp.float32(n),
            "success_by_goal": by_goal,
        }

    return evaluate


def _torso_xy(state: object) -> jax.Array:
    """``(N, 2)`` torso ground position from a batched Brax state (zeros for other envs)."""
    info = getattr(state, "info", {})
    xy = info.get("torso_xy") if isinstance(info, dict) else None
    if xy is None:
        return jnp.zeros((state.reward.shape[0], 2), jnp.float32)
    return xy
