"""Shared, compiled-once fixtures: JIT compilation is the slow part of this suite on the CPU."""

from __future__ import annotations

import functools
import os
import pathlib
from collections.abc import Callable

import jax
import pytest

import bipedrl
from bipedrl.env import BipedEnv

BATCH = 8

# JAX's persistent compilation cache, shared by the pytest-xdist workers, the processes the
# tests start (they inherit the variables) and later runs: a program compiled once is loaded
# from disk wherever it is built again, also by a new jitted function of the same program (each
# `bipedrl eval` in a test builds its own). Programs that compile in under 0.2 s are not kept.
# Set the variables to change either; `rm -r .pytest_cache/jax` empties it.
_CACHE = {
    "JAX_COMPILATION_CACHE_DIR": str(pathlib.Path(__file__).parents[1] / ".pytest_cache" / "jax"),
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.2",
}
for _name, _value in _CACHE.items():
    os.environ.setdefault(_name, _value)
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update(
    "jax_persistent_cache_min_compile_time_secs",
    float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
)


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
