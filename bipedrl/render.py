"""Videos of a policy: greedy MJX rollouts, drawn off-screen by MuJoCo's C renderer.

A rollout records the physics pose (``qpos``) after every action; each pose is then drawn with
``mujoco.Renderer`` on the robot's C model, by a camera that follows the torso, with the goal
as a green disc (and an arrow for its heading, where the task checks it) and the torso's path
so far as a trail of dots. Frames are written as GIF (always) or MP4 (with ``imageio-ffmpeg``).

The OpenGL backend is ``MUJOCO_GL`` when set; otherwise the first of ``egl`` and ``osmesa``
that makes a context in a child process (a process can load only one, so it is probed apart).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib
import os
import pathlib
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedrl import robots
from bipedrl.env import BipedEnv

#: Off-screen backends tried in order when ``MUJOCO_GL`` is not set, and the Debian package
#: that provides each (for error messages).
GL_BACKENDS: dict[str, str] = {"egl": "libegl1", "osmesa": "libosmesa6"}
#: Frames per second of a real-time video (one frame per 0.1 s action).
FPS = round(1.0 / robots.ACTION_SECONDS)
#: Most trail dots drawn per frame (older positions are thinned out).
MAX_TRAIL = 150

_GOAL_RGBA = np.array([0.1, 0.8, 0.2, 0.6], np.float32)
_TRAIL_RGBA = np.array([0.9, 0.5, 0.1, 0.9], np.float32)
_PROBE = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"


class Episode(NamedTuple):
    """One recorded greedy episode.

    Attributes:
        qpos: ``(T + 1, nq)`` physics pose at reset and after each of the ``T`` actions.
        torso_xy: ``(T + 1, 2)`` torso ground position, metres.
        goal: ``(3,)`` goal ``(x_m, y_m, heading_rad)``.
        check_heading: the task also judges the goal's heading.
        success: the episode ended by reaching (or, for ``balance``, surviving) the goal.
        fall: the episode ended by a fall.
    """

    qpos: np.ndarray
    torso_xy: np.ndarray
    goal: np.ndarray
    check_heading: bool
    success: bool
    fall: bool


def _progress(text: str, enabled: bool, end: str = "") -> None:
    if enabled:
        print(f"\r{text:<60}", end=end, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _exec_without_fork_warning() -> Iterator[None]:
    """JAX warns on every fork; these fork only to exec another program at once."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
        yield


def _backend_works(backend: str) -> bool:
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        with _exec_without_fork_warning():
            result = subprocess.run(
                [sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60
            )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return result.returncode == 0


@functools.cache
def select_gl_backend() -> str:
    """Choose and install the off-screen OpenGL backend for this process (once).

    Returns:
        The backend name (``MUJOCO_GL``'s value when set).

    Raises:
        RuntimeError: no backend works, the one ``MUJOCO_GL`` names does not, or PyOpenGL
            is set to another platform.
    """
    from mujoco.rendering.classic import gl_context

    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen in GL_BACKENDS and not _backend_works(chosen):
        raise RuntimeError(
            f"MUJOCO_GL={chosen}: no {chosen} OpenGL context can be made here; install it "
            f"(Debian: apt-get install {GL_BACKENDS[chosen]}) or unset MUJOCO_GL to use "
            "whichever off-screen backend works"
        )
    if not chosen:
        chosen = next((b for b in GL_BACKENDS if _backend_works(b)), "")
        if not chosen:
            raise RuntimeError(
                "no off-screen OpenGL found: install EGL or OSMesa (Debian: apt-get install "
                f"{' '.join(GL_BACKENDS.values())}) or set MUJOCO_GL"
            )
        # MuJoCo read MUJOCO_GL when first imported; later imports and children read it too.
        os.environ["MUJOCO_GL"] = chosen
    context = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa"}.get(chosen)
    if context is not None:
        platform = os.environ.get("PYOPENGL_PLATFORM", chosen)
        if platform.lower() != chosen:
            raise RuntimeError(f"MUJOCO_GL={chosen} but PYOPENGL_PLATFORM={platform}")
        gl_context.GLContext = importlib.import_module(context).GLContext
    return chosen


def make_rollout(
    env: BipedEnv, policy: Callable[[jax.Array], jax.Array]
) -> Callable[[jax.Array, int, int], Episode]:
    """A function running one greedy episode, with ``reset_with_goal`` and one step jitted.

    Args:
        env: the environment.
        policy: jittable ``obs (D,) -> action ()`` int32 (a :class:`bipedrl.Policy`).

    Returns:
        ``run(key, goal_index, max_steps) -> Episode``; the compiled functions are shared by
        every call.
    """
    reset = jax.jit(env.reset_with_goal)
    step = jax.jit(lambda s: env.step(s, policy(s.obs)))
    check_heading = bool(env.task.check_heading)

    def run(key: jax.Array, goal_index: int, max_steps: int) -> Episode:
        state = reset(key, jnp.int32(goal_index))
        poses, xys = [state.pipeline_state.qpos], [state.info["torso_xy"]]
        for _ in range(max_steps):
            state = step(state)
            poses.append(state.pipeline_state.qpos)
            xys.append(state.info["torso_xy"])
            if float(state.done) > 0:
                break
        metrics = jax.device_get(state.metrics)
        return Episode(
            qpos=np.asarray(jax.device_get(poses), np.float64),
            torso_xy=np.asarray(jax.device_get(xys), np.float64),
            goal=np.asarray(jax.device_get(state.info["task"].goal), np.float64),
            check_heading=check_heading,
            success=bool(metrics["success"] > 0),
            fall=bool(metrics["fall"] > 0),
        )

    return run


class FrameRenderer:
    """Draws poses of one robot with a torso-tracking camera, the goal and a trail.

    Use as a context manager, or call :meth:`close`; it owns an OpenGL context.
    """

    def __init__(self, spec: robots.RobotSpec, width: int = 640, height: int = 480):
        """Args:
        spec: the robot.
        width, height: frame size, pixels.
        """
        if width < 1 or height < 1:
            raise ValueError(f"frame size {width}x{height} must be at least 1x1 pixels")
        select_gl_backend()
        # A copy: the off-screen buffer must hold the frame, and the cached model stays as is.
        model = copy.copy(spec.model)
        model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
        model.vis.global_.offheight = max(height, model.vis.global_.offheight)
        self._model = model
        self._data = mujoco.MjData(model)
        self._renderer = mujoco.Renderer(model, height, width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = spec.torso_id
        self.camera.distance = 1.1
        self.camera.azimuth = 135.0
        self.camera.elevation = -25.0

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free the OpenGL context."""
        self._renderer.close()

    def render(
        self,
        qpos: np.ndarray,
        goal: np.ndarray | None = None,
        trail_xy: np.ndarray | None = None,
        check_heading: bool = False,
        reach_radius: float = 0.1,
    ) -> np.ndarray:
        """One frame.

        Args:
            qpos: ``(nq,)`` physics pose.
            goal: ``(3,)`` goal ``(x_m, y_m, heading_rad)``, or None for no marker.
            trail_xy: ``(K, 2)`` past torso ground positions, metres (thinned to
                :data:`MAX_TRAIL`).
            check_heading: draw the goal's heading as an arrow.
            reach_radius: radius of the goal disc, metres.

        Returns:
            ``(height, width, 3)`` uint8 RGB image.
        """
        self._data.qpos[:] = qpos
        mujoco.mj_forward(self._model, self._data)
        self._renderer.update_scene(self._data, camera=self.camera)
        scene = self._renderer.scene
        if goal is not None:
            self._add(
                scene,
                mujoco.mjtGeom.mjGEOM_CYLINDER,
                [reach_radius, 0.002, 0.0],
                [goal[0], goal[1], 0.002],
                _GOAL_RGBA,
            )
            if check_heading:
                tip = goal[:2] + 0.15 * np.array([np.cos(goal[2]), np.sin(goal[2])])
                self._connect(scene, [goal[0], goal[1], 0.01], [tip[0], tip[1], 0.01])
        if trail_xy is not None and len(trail_xy):
            step = max(1, -(-len(trail_xy) // MAX_TRAIL))
            for x, y in trail_xy[::-1][::step]:
                self._add(
                    scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.008] * 3, [x, y, 0.008], _TRAIL_RGBA
                )
        return self._renderer.render()

    @staticmethod
    def _add(
        scene: mujoco.MjvScene,
        kind: mujoco.mjtGeom,
        size: Sequence[float],
        pos: Sequence[float],
        rgba: np.ndarray,
    ) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            kind,
            np.asarray(size, np.float64),
            np.asarray(pos, np.float64),
            np.eye(3).ravel(),
            rgba,
        )
        scene.ngeom += 1

    @staticmethod
    def _connect(scene: mujoco.MjvScene, start: Sequence[float], end: Sequence[float]) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_ARROW,
            np.zeros(3),
            np.zeros(3),
            np.eye(3).ravel(),
            _GOAL_RGBA,
        )
        mujoco.mjv_connector(
            geom,
            mujoco.mjtGeom.mjGEOM_ARROW,
            0.012,
            np.asarray(start, np.float64),
            np.asarray(end, np.float64),
        )
        scene.ngeom += 1


def render_episodes(
    env: BipedEnv,
    episodes: Sequence[Episode],
    width: int = 640,
    height: int = 480,
    progress: bool = False,
) -> np.ndarray:
    """Draw recorded episodes one after another.

    Args:
        env: the environment they were recorded in (its robot and reach radius).
        episodes: the episodes.
        width, height: frame size, pixels.
        progress: report on stderr.

    Returns:
        ``(F, height, width, 3)`` uint8 frames, ``F`` the total number of poses.
    """
    total = sum(len(e.qpos) for e in episodes)
    frames = np.empty((total, height, width, 3), np.uint8)
    i = 0
    with FrameRenderer(env.spec, width, height) as renderer:
        for ep in episodes:
            for t, qpos in enumerate(ep.qpos):
                frames[i] = renderer.render(
                    qpos, ep.goal, ep.torso_xy[: t + 1], ep.check_heading, env.cfg.reach_radius
                )
                i += 1
                if i % 25 == 0 or i == total:
                    _progress(f"rendering frame {i}/{total}", progress)
    if progress:
        print(file=sys.stderr)
    return frames


def render_policy(
    env: BipedEnv,
    policy: Callable[[jax.Array], jax.Array],
    episodes: int = 1,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
    max_steps: int | None = None,
    progress: bool = False,
) -> tuple[np.ndarray, list[Episode]]:
    """Roll out ``episodes`` greedy episodes per goal of the task and draw them.

    Args:
        env: the environment (its task's goals, in order).
        policy: jittable ``obs (D,) -> action ()`` int32.
        episodes: episodes per goal.
        seed: seed of the reset noise.
        width, height: frame size, pixels.
        max_steps: cut each episode after this many actions (default: the episode length).
        progress: report on stderr.

    Returns:
        ``(F, height, width, 3)`` uint8 frames and the recorded episodes.
    """
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    limit = env.episode_length if max_steps is None else max_steps
    if limit < 1:
        raise ValueError(f"max_steps={max_steps} must be >= 1")
    select_gl_backend()  # fail before the rollouts, not after them
    run = make_rollout(env, policy)
    plan = [g for g in range(env.num_goals) for _ in range(episodes)]
    keys = jax.random.split(jax.random.PRNGKey(seed), len(plan))
    recorded = []
    for n, (key, goal) in enumerate(zip(keys, plan, strict=True)):
        _progress(f"episode {n + 1}/{len(plan)} (goal {goal}): rolling out", progress)
        recorded.append(run(key, goal, limit))
        ep = recorded[-1]
        outcome = "success" if ep.success else "fall" if ep.fall else "no goal"
        _progress(
            f"episode {n + 1}/{len(plan)} (goal {goal}): {len(ep.qpos) - 1} actions, {outcome}",
            progress,
            end="\n",
        )
    return render_episodes(env, recorded, width, height, progress), recorded


def write_video(path: str | pathlib.Path, frames: np.ndarray, fps: float = FPS) -> pathlib.Path:
    """Write frames as ``.gif`` or ``.mp4`` (MP4 needs the ``imageio-ffmpeg`` package).

    Args:
        path: output file; its suffix picks the format.
        frames: ``(F, H, W, 3)`` uint8.
        fps: frames per second.

    Returns:
        The path written.
    """
    import imageio.v3 as iio

    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        iio.imwrite(path, frames, extension=".gif", duration=1000.0 / fps, loop=0)
    elif suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError(
                f"{path}: MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                "or write a .gif"
            ) from None
        with _exec_without_fork_warning():
            iio.imwrite(
                path, frames, extension=".mp4", plugin="FFMPEG", fps=fps, macro_block_size=1
            )
    else:
        raise ValueError(f"{path}: the video must end in .mp4 or .gif")
    return path
