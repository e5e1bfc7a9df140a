"""Gymnasium interface: one biped as a ``gymnasium.Env`` (NumPy in and out), for other libraries.

Importing this module (it needs the optional ``gymnasium`` extra: ``pip install "bipedrl[gym]"``)
registers ``bipedrl/<Robot>-<Task>-v0`` for every robot and task, e.g.
``gymnasium.make("bipedrl/Biped4-Front-v0")``; keyword arguments of ``make`` go to
:class:`BipedGymEnv` (``render_mode``, ``width``, ``height``) and on to
:func:`bipedrl.make_env` (any :class:`bipedrl.env_config.EnvConfig` field).

Each instance jits its own ``reset`` and ``step`` once; for thousands of robots at once, use
:class:`bipedrl.BipedEnv` with ``jax.vmap`` instead.
"""

from __future__ import annotations

from typing import Any, ClassVar

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as err:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        'bipedrl.gym needs gymnasium: pip install "bipedrl[gym]" (or gymnasium>=1.0)'
    ) from err

import jax
import numpy as np

from bipedrl.env import make_env
from bipedrl.robots import ROBOTS
from bipedrl.tasks import TASKS

#: Keys of ``info`` returned by :meth:`BipedGymEnv.step` (from ``State.metrics``).
INFO_KEYS: tuple[str, ...] = ("success", "fall", "timeout", "dist_m", "heading_err_deg", "energy_j")


class BipedGymEnv(gymnasium.Env):
    """One biped robot as a Gymnasium environment.

    Actions are joint-action indices in ``Discrete(3**M)``; observations are the paper's flags
    (``int8`` in ``{-1, 0, 1}``, ``observation='binary'``) or flags plus physics quantities
    (``float32``, ``observation='rich'``). ``terminated`` is a success or fall, ``truncated``
    a timeout alone (``info['truncation']`` of the Brax state).

    Attributes:
        env: the wrapped :class:`bipedrl.BipedEnv`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        robot: str = "biped4",
        task: str = "front",
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        **env_overrides: Any,
    ):
        """Args:
        robot: one of :data:`bipedrl.ROBOTS`.
        task: one of :data:`bipedrl.TASKS` or ``custom`` (with ``goals=...``).
        render_mode: None or ``rgb_array``.
        width, height: frame size of :meth:`render`, pixels.
        **env_overrides: other :class:`bipedrl.env_config.EnvConfig` fields.
        """
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} must be None or 'rgb_array'")
        self.env = make_env(robot, task, **env_overrides)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(self.env.num_actions)
        size = (self.env.observation_size,)
        if self.env.cfg.observation == "binary":
            self.observation_space = spaces.Box(-1, 1, size, np.int8)
        else:
            self.observation_space = spaces.Box(-np.inf, np.inf, size, np.float32)
        self._reset = jax.jit(self.env.reset)
        self._step = jax.jit(self.env.step)
        self._state: Any = None
        self._trail: list[np.ndarray] = []
        self._size = (width, height)
        self._renderer: Any = None

    def _obs(self) -> np.ndarray:
        return np.asarray(jax.device_get(self._state.obs), self.observation_space.dtype)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (a random goal of the task); ``seed`` seeds this and later resets."""
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        self._state = self._reset(key)
        self._trail = [np.asarray(self._state.info["torso_xy"])]
        goal = np.asarray(jax.device_get(self._state.info["task"].goal), np.float64)
        return self._obs(), {"goal": goal}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one 0.1 s joint action.

        Returns:
            ``(obs, reward, terminated, truncated, info)``; ``info`` holds :data:`INFO_KEYS`.
        """
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._state = self._step(self._state, np.int32(action))
        self._trail.append(np.asarray(self._state.info["torso_xy"]))
        done = bool(self._state.done > 0)
        truncated = done and bool(self._state.info["truncation"] > 0)
        metrics = jax.device_get(self._state.metrics)
        info = {k: float(metrics[k]) for k in INFO_KEYS}
        return self._obs(), float(self._state.reward), done and not truncated, truncated, info

    def render(self) -> np.ndarray | None:
        """The current frame ``(height, width, 3)`` uint8 with ``render_mode='rgb_array'``."""
        if self.render_mode is None or self._state is None:
            return None
        from bipedrl import render

        if self._renderer is None:
            self._renderer = render.FrameRenderer(self.env.spec, *self._size)
        return self._renderer.render(
            np.asarray(self._state.pipeline_state.qpos, np.float64),
            np.asarray(self._state.info["task"].goal, np.float64),
            np.asarray(self._trail),
            bool(self.env.task.check_heading),
            self.env.cfg.reach_radius,
        )

    def close(self) -> None:
        """Free the renderer's OpenGL context, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def env_id(robot: str, task: str) -> str:
    """Gymnasium id: ``("biped4", "front_back")`` -> ``"bipedrl/Biped4-FrontBack-v0"``."""
    name = "".join(part.capitalize() for part in task.split("_"))
    return f"bipedrl/{robot.capitalize()}-{name}-v0"


def register_all() -> tuple[str, ...]:
    """Register every robot and task with Gymnasium (idempotent); returns the ids."""
    ids = []
    for robot in ROBOTS:
        for task in TASKS:
            ids.append(env_id(robot, task))
            if ids[-1] not in gymnasium.registry:
                gymnasium.register(
                    ids[-1],
                    entry_point=BipedGymEnv,
                    kwargs={"robot": robot, "task": task},
                )
    return tuple(ids)


#: Every registered Gymnasium id.
ENV_IDS: tuple[str, ...] = register_all()
