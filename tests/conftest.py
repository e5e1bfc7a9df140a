"""Shared, compiled-once fixtures: JIT compilation is the slow part of this suite on the CPU."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import pytest

import bipedrl
from bipedrl.env import BipedEnv

BATCH = 8


class Compiled:
    """One robot's environments with their jitted, vmapped functions, compiled once.

    ``step`` reads the task from the state, so one compiled step serves every task.
    """

    def __init__(self, robot: str):
        self.robot = robot
        self.env = bipedrl.make_env(robot, "front")
        self.step = jax.jit(jax.vmap(self.env.step))
        self._envs: dict[str, BipedEnv] = {}
        self._resets: dict[str, Callable] = {}

    def env_for(self, task: str) -> BipedEnv:
        if task not in self._envs:
            self._envs[task] = bipedrl.make_env(self.robot, task)
        return self._envs[task]

    def reset(self, task: str) -> Callable:
        if task not in self._resets:
            self._resets[task] = jax.jit(jax.vmap(self.env_for(task).reset))
        return self._resets[task]


@functools.cache
def _compiled(robot: str) -> Compiled:
    return Compiled(robot)


@pytest.fixture(params=bipedrl.ROBOTS, scope="session")
def compiled(request: pytest.FixtureRequest) -> Compiled:
    """Parametrised over both robots."""
    return _compiled(request.param)


@pytest.fixture(scope="session")
def compiled4() -> Compiled:
    """The 4-motor robot only."""
    return _compiled("biped4")
