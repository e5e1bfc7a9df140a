"""Reference simulator: the action semantics of :mod:`bipedrl` on MuJoCo's C engine.

This mirrors, step for step, what the MJX environment does with one joint action, and is
the trusted long-horizon simulator of the tests and the CPU baseline of the benchmarks:

* reset: ``mj_resetDataKeyframe(model, data, "stand")`` (optionally with another ``qpos``);
  the motor targets start at ``spec.stand_ctrl``;
* one action (0.1 s): ``dirs = decode(index, motors)``;
  ``target = clip(target + dirs * params.action_step, spec.ctrl_low, spec.ctrl_high)``;
  ``data.ctrl[:] = target``; then ``spec.substeps`` calls of ``mj_step``;
* fallen: torso height below ``params.fall_height`` or torso tilt above
  ``params.fall_tilt_deg``.

Heading (yaw) is the angle of the torso's x-axis projected on the ground plane, measured
counter-clockwise from world +x; the robot faces +x at the stand pose.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

from bipedrl import robots

if TYPE_CHECKING:
    from bipedrl.env_config import PhysicsOptions


class Trajectory(NamedTuple):
    """What happened during a rollout; row ``t`` is the state right after action ``t``.

    Attributes:
        torso_pos: ``(T, 3)`` torso body position in world frame, metres.
        yaw: ``(T,)`` torso heading in radians, unwrapped (cumulative: a full turn reads 2π).
        tilt: ``(T,)`` angle between the torso z-axis and world z, radians.
        feet_pos: ``(T, 2, 3)`` right and left sole sites in world frame, metres.
        fallen: ``(T,)`` bool, the fall condition after the action.
        ctrl: ``(T, M)`` motor targets applied during the action, radians.
        qpos: ``(T, nq)`` generalised positions.
        energy: ``(T,)`` joules spent by the motors during the action: the sum over substeps
            and motors of ``|actuator_force * joint_velocity| * timestep``.
    """

    torso_pos: np.ndarray
    yaw: np.ndarray
    tilt: np.ndarray
    feet_pos: np.ndarray
    fallen: np.ndarray
    ctrl: np.ndarray
    qpos: np.ndarray
    energy: np.ndarray


def decode(index: int, motors: int) -> np.ndarray:
    """NumPy twin of :func:`bipedrl.actions.decode` for one index.

    Args:
        index: joint-action index in ``[0, 3**motors)``.
        motors: number of motors ``M``.

    Returns:
        ``(M,)`` int array of directions in {-1, 0, +1}.
    """
    return (int(index) // 3 ** np.arange(motors)) % 3 - 1


def torso_yaw(xmat: np.ndarray) -> float:
    """Heading of a body from its rotation matrix.

    Args:
        xmat: ``(9,)`` or ``(3, 3)`` body-to-world rotation (``data.xmat[body]``).

    Returns:
        Angle in ``(-π, π]`` radians of the body x-axis projected on the ground, from world +x.
    """
    r = np.asarray(xmat).reshape(3, 3)
    return float(np.arctan2(r[1, 0], r[0, 0]))


def torso_tilt(xmat: np.ndarray) -> float:
    """Angle between a body's z-axis and world z.

    Args:
        xmat: ``(9,)`` or ``(3, 3)`` body-to-world rotation (``data.xmat[body]``).

    Returns:
        Tilt in ``[0, π]`` radians (0 when upright).
    """
    r = np.asarray(xmat).reshape(3, 3)
    return float(np.arccos(np.clip(r[2, 2], -1.0, 1.0)))


def rollout(
    robot: str,
    actions: np.ndarray,
    qpos0: np.ndarray | None = None,
    physics: PhysicsOptions | None = None,
) -> Trajectory:
    """Run a sequence of joint actions on the C engine from the standing keyframe.

    Args:
        robot: robot name, one of :data:`bipedrl.robots.ROBOTS`.
        actions: ``(T,)`` int array of joint-action indices in ``[0, 3**M)``.
        qpos0: optional ``(nq,)`` initial generalised positions replacing the keyframe's
            (e.g. the stand pose plus reset noise); targets still start at ``stand_ctrl``.
        physics: the environment's :class:`bipedrl.env_config.PhysicsOptions` (substeps and
            solver iterations); ``None`` keeps the MJCF's.

    Returns:
        The :class:`Trajectory`, one row per action, recorded after the action.
    """
    spec = robots.load(robot, physics)
    model = spec.model
    actions = np.asarray(actions)
    if actions.ndim != 1 or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be a 1-D int array, got {actions.dtype} {actions.shape}")
    n_act = 3**spec.motors
    if actions.size and (actions.min() < 0 or actions.max() >= n_act):
        raise ValueError(f"actions must lie in [0, {n_act}) for robot {robot!r}")

    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")
    mujoco.mj_resetDataKeyframe(model, data, key)
    if qpos0 is not None:
        qpos0 = np.asarray(qpos0, dtype=np.float64)
        if qpos0.shape != (model.nq,):
            raise ValueError(f"qpos0 must have shape ({model.nq},), got {qpos0.shape}")
        data.qpos[:] = qpos0
    mujoco.mj_forward(model, data)

    t_len, m = actions.size, spec.motors
    torso_pos = np.zeros((t_len, 3))
    yaw = np.zeros(t_len)
    tilt = np.zeros(t_len)
    feet = np.zeros((t_len, 2, 3))
    ctrl = np.zeros((t_len, m))
    qpos = np.zeros((t_len, model.nq))
    energy = np.zeros(t_len)

    target = spec.stand_ctrl.copy()
    step = spec.params.action_step
    dt = model.opt.timestep
    dof = spec.dof_adr
    for t, a in enumerate(actions):
        target = np.clip(target + decode(a, m) * step, spec.ctrl_low, spec.ctrl_high)
        data.ctrl[:] = target
        e = 0.0
        for _ in range(spec.substeps):
            mujoco.mj_step(model, data)
            e += float(np.sum(np.abs(data.actuator_force * data.qvel[dof]))) * dt
        xmat = data.xmat[spec.torso_id]
        torso_pos[t] = data.xpos[spec.torso_id]
        yaw[t] = torso_yaw(xmat)
        tilt[t] = torso_tilt(xmat)
        feet[t] = data.site_xpos[spec.foot_site_ids]
        ctrl[t] = target
        qpos[t] = data.qpos
        energy[t] = e

    yaw = np.unwrap(yaw)
    fallen = (torso_pos[:, 2] < spec.params.fall_height) | (
        tilt > np.deg2rad(spec.params.fall_tilt_deg)
    )
    return Trajectory(torso_pos, yaw, tilt, feet, fallen, ctrl, qpos, energy)
