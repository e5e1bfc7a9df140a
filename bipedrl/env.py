"""``BipedEnv``: the paper's biped in MuJoCo MJX as a Brax environment with discrete actions.

One action lasts 0.1 s: each motor's position target moves by -1/0/+1 action steps (clipped to
its joint range), then the physics runs ``spec.substeps`` steps (the MJCF's 5 of 0.02 s unless
``EnvConfig.physics`` says otherwise). ``reset`` and ``step`` are pure and work under
``jax.jit`` and ``jax.vmap``; the environment does not reset itself, so ``State.obs`` after a
final step is the true next observation (the trainer, or ``brax.envs.training.wrap``, resets).
``State.info`` holds ``task`` (a :class:`TaskState`) and ``truncation`` (1.0 when the episode
ended by timeout alone), so a termination is ``done and not truncation``, and ``torso_xy``
(the torso's ground position, metres).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from bipedrl import actions, encoding, rewards, robots
from bipedrl._mjx import mjx
from bipedrl.env_config import EnvConfig, PhysicsOptions, RewardWeights
from bipedrl.tasks import make_task

#: Torso tilt below which the robot counts as stable on the goal, degrees.
STABLE_TILT_DEG = 25.0

#: Any generalised velocity above this (rad/s or m/s) means the simulation exploded.
MAX_QVEL = 1e3


@struct.dataclass
class TaskState:
    """Per-episode task state (one robot; leading axes under ``vmap``).

    Attributes:
        goal: ``(3,)`` goal ``(x_m, y_m, heading_rad)``.
        start_dist: distance to the goal at reset, metres.
        steps: actions taken this episode.
        goal_counter: consecutive stable actions on the goal.
        prev_dirs: ``(HISTORY, M)`` int32 previous actions, newest first.
        target: ``(M,)`` motor position targets, radians.
        prev_score: shaped score after the previous action.
        check_heading: success also needs the goal's heading (from the task).
        survive: success is lasting the episode without a fall (from the task).
        push_seed: uint32 seed of the episode's push directions (``env.push_speed``); a seed
            rather than a key so that states reset from raw and typed keys stay alike.
    """

    goal: jax.Array
    start_dist: jax.Array
    steps: jax.Array
    goal_counter: jax.Array
    prev_dirs: jax.Array
    target: jax.Array
    prev_score: jax.Array
    check_heading: jax.Array
    survive: jax.Array
    push_seed: jax.Array


def _wrap_deg(a: jax.Array) -> jax.Array:
    """Angle in degrees -> (-180, 180]."""
    return 180.0 - jnp.mod(180.0 - a, 360.0)


class BipedEnv(Env):
    """The biped environment.

    Attributes:
        cfg: the :class:`EnvConfig`.
        spec: the robot's :class:`bipedrl.robots.RobotSpec`.
        task: the :class:`bipedrl.tasks.Task`.
        motors: number of motors ``M``.
        num_actions: ``3**M`` joint actions; an action is an int32 index.
    """

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        self.spec = robots.load(cfg.robot, cfg.physics)
        self.task = make_task(cfg)
        self.motors = self.spec.motors
        self.num_actions = actions.num_actions(self.motors)
        self._mx = mjx.put_model(self.spec.model)
        self._stand = _standing_data(self.spec)
        self._goals = jnp.asarray(
            np.concatenate([self.task.goals[:, :2], np.deg2rad(self.task.goals[:, 2:])], axis=1)
        )

    # -- Brax interface ---------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        extra = 3 * self.motors + 10 if self.cfg.observation == "rich" else 0
        return encoding.size(self.motors) + extra

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "mjx"

    def reset(self, rng: jax.Array) -> State:
        """Stand the robot at the origin with noisy motor targets and sample a goal.

        The physics starts from the standing keyframe computed once by MuJoCo's C engine;
        the noise is in the targets, so the first action starts from a perturbed command.

        Args:
            rng: a PRNG key (not rebound; split inside).

        Returns:
            The first :class:`brax.envs.base.State`.
        """
        k_goal, k_rest = jax.random.split(rng)
        return self.reset_with_goal(k_rest, jax.random.randint(k_goal, (), 0, self.num_goals))

    @property
    def num_goals(self) -> int:
        """Number of goals of the task."""
        return self._goals.shape[0]

    @property
    def episode_length(self) -> int:
        """Actions before a timeout."""
        return self.cfg.episode_length

    def reset_with_goal(self, rng: jax.Array, goal_index: jax.Array) -> State:
        """Like :meth:`reset`, with the goal chosen by index into the task's goals.

        Args:
            rng: a PRNG key for the noise (and the episode's pushes, ``env.push_speed``).
            goal_index: int32 in ``[0, num_goals)``.
        """
        spec = self.spec
        goal = self._goals[goal_index]
        k_noise = rng
        noise = jax.random.uniform(
            k_noise, (self.motors,), minval=-self.cfg.reset_noise, maxval=self.cfg.reset_noise
        )
        target = jnp.clip(jnp.asarray(spec.stand_ctrl) + noise, spec.ctrl_low, spec.ctrl_high)
        data = self._stand.replace(ctrl=target.astype(self._stand.ctrl.dtype))
        m = self._measure(data)
        start_dist = jnp.linalg.norm(goal[:2] - m["xy"])
        task = TaskState(
            goal=goal,
            start_dist=start_dist,
            steps=jnp.zeros((), jnp.int32),
            goal_counter=jnp.zeros((), jnp.int32),
            prev_dirs=jnp.zeros((encoding.HISTORY, self.motors), jnp.int32),
            target=target.astype(jnp.float32),
            prev_score=jnp.zeros((), jnp.float32),
            check_heading=jnp.asarray(self.task.check_heading),
            survive=jnp.asarray(self.task.survive),
            push_seed=jax.random.bits(jax.random.fold_in(rng, 1), dtype=jnp.uint32),
        )
        q = self._quantities(m, task)
        terms = rewards.terms(
            self._reward_inputs(m, q, task), self.cfg.weights, self.episode_length
        )
        task = task.replace(prev_score=rewards.score(terms))
        flags = self._flags(m, q, task, jnp.zeros((), bool))
        zero = jnp.zeros((), jnp.float32)
        metrics = {name: zero for name in self.metric_names}
        info: dict[str, Any] = {"task": task, "truncation": zero, "torso_xy": m["xy"]}
        return State(data, self._observe(flags, data, m, q, task), zero, zero, metrics, info)

    def step(self, state: State, action: jax.Array) -> State:
        """Apply one joint action for 0.1 s.

        Args:
            state: the current state (not done; a done state must be reset first).
            action: int32 joint-action index in ``[0, 3**M)`` (shape ``()`` or ``(1,)``).

        Returns:
            The next state; ``obs`` is the true next observation even when ``done``.
        """
        spec, cfg = self.spec, self.cfg
        task: TaskState = state.info["task"]
        dirs = actions.decode(jnp.asarray(action).reshape(()), self.motors)
        target = jnp.clip(
            task.target + dirs * spec.params.action_step, spec.ctrl_low, spec.ctrl_high
        ).astype(jnp.float32)
        data = self._push(state.pipeline_state.replace(ctrl=target), task)
        data, energy = self._simulate(data)
        # A step that blew up ends the episode as a fall; its physics is replaced by the
        # standing keyframe so that nothing computed from it (obs, reward, metrics) is NaN.
        fault = physics_fault(data)
        stand = self._stand.replace(ctrl=target.astype(self._stand.ctrl.dtype))
        data = jax.tree.map(lambda s, d: jnp.where(fault, s, d), stand, data)
        energy = jnp.where(fault, 0.0, energy)
        m = self._measure(data)
        m = {**m, "fallen": m["fallen"] | fault, "nonfinite": fault}
        steps = task.steps + 1
        prev_dirs = jnp.concatenate([dirs[None], task.prev_dirs[:-1]], axis=0)
        task = task.replace(steps=steps, prev_dirs=prev_dirs, target=target)
        q = self._quantities(m, task)

        fallen = m["fallen"]
        on_goal = (q["dist"] <= cfg.reach_radius) & ~fallen & (m["tilt"] < STABLE_TILT_DEG)
        heading_ok = jnp.abs(q["heading_err"]) <= cfg.heading_tolerance_deg
        on_goal &= heading_ok | ~task.check_heading
        counter = jnp.where(on_goal, task.goal_counter + 1, 0)
        timeout = steps >= cfg.episode_length
        success = ~fallen & jnp.where(task.survive, timeout, counter >= cfg.goal_hold_steps)
        done = success | fallen | timeout
        task = task.replace(goal_counter=counter)

        terms = rewards.terms(self._reward_inputs(m, q, task), cfg.weights, self.episode_length)
        shaped = rewards.score(terms)
        reward = rewards.reward(shaped, task.prev_score, success, done, cfg.reward)
        task = task.replace(prev_score=shaped)
        flags = self._flags(m, q, task, done)
        metrics = {
            **terms,
            "terminal": rewards.terminal_value(success, done),
            "dist_m": q["dist"],
            "heading_err_deg": jnp.abs(q["heading_err"]),
            "energy_j": energy,
            "fall": fallen.astype(jnp.float32),
            "success": success.astype(jnp.float32),
            "on_goal": on_goal.astype(jnp.float32),
            "timeout": (timeout & ~success & ~fallen).astype(jnp.float32),
            "nonfinite": m["nonfinite"].astype(jnp.float32),
        }
        info = {**state.info, "task": task, "truncation": metrics["timeout"], "torso_xy": m["xy"]}
        return state.replace(
            pipeline_state=data,
            obs=self._observe(flags, data, m, q, task),
            reward=reward,
            done=done.astype(jnp.float32),
            metrics=metrics,
            info=info,
        )

    #: Names of the per-step metrics in ``State.metrics``.
    metric_names: tuple[str, ...] = (
        *rewards.TERMS,
        "terminal",
        "dist_m",
        "heading_err_deg",
        "energy_j",
        "fall",
        "success",
        "on_goal",
        "timeout",
        "nonfinite",
    )

    # -- pieces -----------------------------------------------------------------------------
    def _push(self, data: mjx.Data, task: TaskState) -> mjx.Data:
        """Add ``env.push_speed`` m/s of horizontal torso velocity if this action is a push's.

        Pushes come at actions ``push_interval``, ``2 * push_interval``, ... of the episode
        (``task.steps`` counts the actions before this one), each in a direction drawn from
        ``task.push_seed`` and the action's index. Without pushes the data is returned as is.
        """
        cfg = self.cfg
        if cfg.push_speed == 0.0:
            return data
        due = (task.steps + 1) % cfg.push_interval == 0
        angle = jax.random.uniform(
            jax.random.fold_in(jax.random.key(task.push_seed), task.steps), (), maxval=2.0 * jnp.pi
        )
        kick = jnp.where(due, cfg.push_speed, 0.0) * jnp.stack([jnp.cos(angle), jnp.sin(angle)])
        # The free joint's first three dofs are the torso's linear velocity in the world frame.
        return data.replace(qvel=data.qvel.at[:2].add(kick.astype(data.qvel.dtype)))

    def _simulate(self, data: mjx.Data) -> tuple[mjx.Data, jax.Array]:
        """``substeps`` physics steps; returns the data and the motors' energy in joules."""
        dof = self.spec.dof_adr
        dt = self.spec.model.opt.timestep

        def substep(d: mjx.Data, _: None) -> tuple[mjx.Data, jax.Array]:
            d = mjx.step(self._mx, d)
            power = jnp.sum(jnp.abs(d.actuator_force * d.qvel[dof]))
            return d, power * dt

        data, energy = jax.lax.scan(substep, data, None, length=self.spec.substeps)
        return data, jnp.sum(energy)

    def _measure(self, data: mjx.Data) -> dict[str, jax.Array]:
        """Torso pose and feet from the physics, with non-finite values made safe."""
        spec = self.spec
        nonfinite = physics_fault(data)
        rot = jnp.nan_to_num(data.xmat[spec.torso_id])
        pos = jnp.nan_to_num(data.xpos[spec.torso_id])
        feet = jnp.nan_to_num(data.site_xpos[spec.foot_site_ids])
        yaw = jnp.arctan2(rot[1, 0], rot[0, 0])
        tilt = jnp.degrees(jnp.arccos(jnp.clip(rot[2, 2], -1.0, 1.0)))
        fallen = nonfinite | (pos[2] < spec.params.fall_height) | (tilt > spec.params.fall_tilt_deg)
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        d = feet[0] - feet[1]
        return {
            "xy": pos[:2],
            "yaw": yaw,
            "rot": rot,
            "tilt": tilt,
            "tilt_x": jnp.degrees(jnp.arcsin(jnp.clip(-rot[2, 0], -1.0, 1.0))),
            "tilt_y": jnp.degrees(jnp.arcsin(jnp.clip(rot[2, 1], -1.0, 1.0))),
            "right_ahead": c * d[0] + s * d[1],
            "feet_sep": jnp.abs(-s * d[0] + c * d[1]),
            "sole_height": feet[:, 2],
            "fallen": fallen,
            "nonfinite": nonfinite,
        }

    def _quantities(self, m: dict[str, jax.Array], task: TaskState) -> dict[str, jax.Array]:
        """Goal-relative quantities: distance, bearing and heading error (degrees)."""
        to_goal = task.goal[:2] - m["xy"]
        dist = jnp.linalg.norm(to_goal)
        bearing = _wrap_deg(jnp.degrees(jnp.arctan2(to_goal[1], to_goal[0]) - m["yaw"]))
        heading_err = _wrap_deg(jnp.degrees(task.goal[2] - m["yaw"]))
        angle = jnp.where(dist > self.cfg.reach_radius, bearing, heading_err)
        return {
            "dist": dist,
            "heading_err": heading_err,
            "angle_flag_deg": jnp.mod(jnp.round(angle), 360.0),
            "to_goal": to_goal,
        }

    def _reward_inputs(
        self, m: dict[str, jax.Array], q: dict[str, jax.Array], task: TaskState
    ) -> rewards.Inputs:
        return rewards.Inputs(
            steps=task.steps,
            dist_m=q["dist"],
            start_dist_m=task.start_dist,
            heading_err_deg=jnp.abs(q["heading_err"]),
            feet_sep_m=m["feet_sep"],
        )

    def _flags(
        self, m: dict[str, jax.Array], q: dict[str, jax.Array], task: TaskState, done: jax.Array
    ) -> jax.Array:
        return encoding.encode(
            encoding.Quantities(
                prev_dirs=task.prev_dirs,
                dist_m=q["dist"],
                angle_deg=q["angle_flag_deg"],
                tilt_x_deg=m["tilt_x"],
                tilt_y_deg=m["tilt_y"],
                feet_sep_m=m["feet_sep"],
                right_ahead_m=m["right_ahead"],
                sole_height_m=m["sole_height"],
                goal_counter=task.goal_counter,
                steps=task.steps,
                terminal=done,
            ),
            self.spec.params.foot_lift,
        )

    def _observe(
        self,
        flags: jax.Array,
        data: mjx.Data,
        m: dict[str, jax.Array],
        q: dict[str, jax.Array],
        task: TaskState,
    ) -> jax.Array:
        if self.cfg.observation == "binary":
            return flags
        spec = self.spec
        c, s = jnp.cos(m["yaw"]), jnp.sin(m["yaw"])
        g = q["to_goal"]
        goal_h = jnp.clip(jnp.stack([c * g[0] + s * g[1], -s * g[0] + c * g[1]]), -2.0, 2.0)
        err = jnp.radians(q["heading_err"])
        extra = jnp.concatenate(
            [
                data.qpos[spec.qpos_adr],
                data.qvel[spec.dof_adr],
                task.target,
                -m["rot"][2, :],
                data.qvel[3:6],
                goal_h,
                jnp.stack([jnp.sin(err), jnp.cos(err)]),
            ]
        )
        return jnp.concatenate([flags.astype(jnp.float32), jnp.nan_to_num(extra)])


def physics_fault(data: mjx.Data) -> jax.Array:
    """Whether the physics state is broken: a non-finite ``qpos``/``qvel`` or ``|qvel|`` above
    :data:`MAX_QVEL`; a bool scalar (one robot)."""
    finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
    return ~finite | jnp.any(jnp.abs(data.qvel) > MAX_QVEL)


def _standing_data(spec: robots.RobotSpec) -> mjx.Data:
    """The standing keyframe after ``mj_forward`` in the C engine, as MJX data."""
    data = mujoco.MjData(spec.model)
    mujoco.mj_resetDataKeyframe(spec.model, data, spec.model.key("stand").id)
    mujoco.mj_forward(spec.model, data)
    return mjx.put_data(spec.model, data)


_OVERRIDES = tuple(f for f in EnvConfig.__dataclass_fields__ if f not in ("robot", "task"))


def make_env(robot: str = "biped4", task: str = "front", **overrides: Any) -> BipedEnv:
    """Build a :class:`BipedEnv`.

    Args:
        robot: one of :data:`bipedrl.ROBOTS`.
        task: one of :data:`bipedrl.TASKS` or ``custom``.
        **overrides: any other :class:`EnvConfig` field; ``weights`` and ``physics`` may be
            dicts (e.g. ``physics={"substeps": 10}``).

    Raises:
        ValueError: an unknown robot, task or override key, or a value out of range.
    """
    unknown = sorted(set(overrides) - set(_OVERRIDES))
    if unknown:
        raise ValueError(f"unknown env override(s) {unknown}; allowed: {', '.join(_OVERRIDES)}")
    if isinstance(overrides.get("weights"), dict):
        overrides["weights"] = RewardWeights(**overrides["weights"])
    if isinstance(overrides.get("physics"), dict):
        overrides["physics"] = PhysicsOptions(**overrides["physics"])
    if "goals" in overrides:
        overrides["goals"] = tuple(tuple(float(v) for v in g) for g in overrides["goals"])
    return BipedEnv(EnvConfig(robot=robot, task=task, **overrides))
