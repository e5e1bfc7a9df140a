"""A chain MDP written as a Brax environment, for testing the learner on a problem it was not
written for: ``length`` cells, start in cell 0, action 1 moves right and 0 left; reaching the
last cell ends the episode with +1, every other step pays ``step_reward`` (a cost of 0.05 by
default), and ``episode_length`` steps end it by timeout."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class ToyEnv(Env):
    """What the toy environments share: one discrete action index per step, no physics."""

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "toy"


class ChainEnv(ToyEnv):
    """The chain; ``num_actions`` actions, of which only 0 (left) and 1 (right) move."""

    def __init__(
        self,
        length: int = 8,
        episode_length: int = 20,
        num_actions: int = 3,
        step_reward: float = -0.05,
    ):
        self.length = length
        self.step_reward = step_reward
        self.episode_length = episode_length
        self.num_actions = num_actions

    @property
    def observation_size(self) -> int:
        return self.length + 1

    def _obs(self, pos: jax.Array, t: jax.Array) -> jax.Array:
        return jnp.concatenate(
            [jax.nn.one_hot(pos, self.length), (t / self.episode_length)[None]]
        ).astype(jnp.float32)

    def reset(self, rng: jax.Array) -> State:
        del rng
        zero = jnp.zeros((), jnp.float32)
        info = {"pos": jnp.int32(0), "t": jnp.int32(0), "truncation": zero}
        metrics = {"success": zero, "fall": zero, "timeout": zero}
        return State(None, self._obs(jnp.int32(0), jnp.int32(0)), zero, zero, metrics, info)

    def step(self, state: State, action: jax.Array) -> State:
        move = jnp.where(action == 1, 1, jnp.where(action == 0, -1, 0))
        pos = jnp.clip(state.info["pos"] + move, 0, self.length - 1)
        t = state.info["t"] + 1
        goal = pos == self.length - 1
        timeout = (t >= self.episode_length) & ~goal
        reward = jnp.where(goal, 1.0, self.step_reward).astype(jnp.float32)
        done = (goal | timeout).astype(jnp.float32)
        f = lambda b: b.astype(jnp.float32)  # noqa: E731
        return state.replace(
            obs=self._obs(pos, t),
            reward=reward,
            done=done,
            metrics={"success": f(goal), "fall": jnp.zeros((), jnp.float32), "timeout": f(timeout)},
            info={"pos": pos, "t": t, "truncation": f(timeout)},
        )


class GoalOutcomeEnv(ToyEnv):
    """Three goals whose episodes end at the second action, whatever the actions: goal 0 stands
    on its goal at the first action and falls at the second, goal 1 falls without reaching it,
    goal 2 stands on it and succeeds. For the evaluator's accounting of where falls come."""

    num_goals = 3
    num_actions = 2
    episode_length = 5

    @property
    def observation_size(self) -> int:
        return 1

    def reset(self, rng: jax.Array) -> State:
        return self.reset_with_goal(rng, jnp.int32(0))

    def reset_with_goal(self, rng: jax.Array, goal: jax.Array) -> State:
        del rng
        zero = jnp.zeros((), jnp.float32)
        metrics = {"success": zero, "fall": zero, "timeout": zero, "on_goal": zero}
        info = {"goal": goal, "t": jnp.int32(0), "truncation": zero}
        return State(None, jnp.zeros((1,), jnp.float32), zero, zero, metrics, info)

    def step(self, state: State, action: jax.Array) -> State:
        del action
        goal, t = state.info["goal"], state.info["t"] + 1
        f = lambda b: jnp.asarray(b).astype(jnp.float32)  # noqa: E731
        end = t >= 2
        metrics = {
            "success": f(end & (goal == 2)),
            "fall": f(end & (goal != 2)),
            "timeout": f(False),
            "on_goal": f((t == 1) & (goal != 1) | (end & (goal == 2))),
        }
        return state.replace(
            done=f(end),
            metrics=metrics,
            info={"goal": goal, "t": t, "truncation": f(False)},
        )
