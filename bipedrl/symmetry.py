"""Left-right mirror images of states and actions, for symmetric data augmentation.

Reflecting a symmetric robot and its world through the robot's sagittal plane (``y -> -y`` in
the torso frame) maps every trajectory onto another one the physics allows: the right leg
does what the left did, yaw and roll rotations change sign, a goal on the left becomes one on
the right. The reward only sees distances, the unsigned heading error and the feet's side
separation, so a transition and its mirror image earn the same reward. With
``dqn.mirror=true`` the trainer mirrors each sampled transition with probability 1/2, so
experience of turning right also teaches turning left.

:func:`motor_mirror` derives, from the MJCF alone, which motor mirrors which and with what
sign, and refuses a robot whose bodies, geoms or joints are not mirror-symmetric. The other
functions are pure and jittable.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedrl import _validate, actions, encoding, replay, robots
from bipedrl.config import Q_RULES

#: Positions and axes closer than this count as equal, metres (or unit-vector components).
TOLERANCE = 1e-6


class Mirror(NamedTuple):
    """How motors map onto each other under the left-right mirror.

    Attributes:
        partner: ``(M,)`` int, the motor that mirrors each motor (itself on the midline).
        sign: ``(M,)`` int, +1 where the mirrored rotation has the partner's sign, -1 where
            it is reversed (yaw and roll joints; pitch joints keep their sign).
        actions: ``(3**M,)`` int32, the mirrored joint action of every joint action.
    """

    partner: np.ndarray
    sign: np.ndarray
    actions: np.ndarray


def _reflect(v: np.ndarray) -> np.ndarray:
    """Reflect positions (polar vectors) ``(..., 3)`` through the xz plane."""
    return v * np.array([1.0, -1.0, 1.0])


def _reflect_axis(v: np.ndarray) -> np.ndarray:
    """Reflect rotation axes (pseudovectors) ``(..., 3)`` through the xz plane."""
    return v * np.array([-1.0, 1.0, -1.0])


def _line(axes: np.ndarray) -> np.ndarray:
    """Unit axes ``(..., 3)`` signed so that their first non-zero component is positive."""
    first = np.argmax(np.abs(axes) > TOLERANCE, axis=-1)[..., None]
    return axes * np.sign(np.take_along_axis(axes, first, axis=-1))


def _match(points: np.ndarray, targets: np.ndarray) -> np.ndarray | None:
    """The one-to-one map of points onto equal targets, or ``None`` if there is none."""
    d = np.linalg.norm(points[:, None, :] - targets[None, :, :], axis=-1)
    best = d.argmin(axis=1)
    found = np.all(d[np.arange(len(points)), best] < TOLERANCE)
    return best if found and len(set(best.tolist())) == len(points) else None


def _reflect_frames(xmat: np.ndarray) -> np.ndarray:
    """Reflect orientations ``(n, 9)`` through the xz plane: ``S R S``, ``S = diag(1, -1, 1)``."""
    flip = np.array([1.0, -1.0, 1.0])
    return (xmat.reshape(-1, 3, 3) * flip[None, :, None] * flip[None, None, :]).reshape(-1, 9)


def _check_mirrored(
    name: str, what: str, place: np.ndarray, mirrored_place: np.ndarray, same: np.ndarray
) -> None:
    """Raise unless every row of ``(place, same)`` has a mirror row ``(mirrored_place, same)``."""
    a = np.concatenate([mirrored_place, same], axis=1)
    b = np.concatenate([place, same], axis=1)
    if _match(a, b) is None:
        raise ValueError(f"robot {name!r} is not left-right symmetric: its {what} differ")


def _check_bodies_geoms_sites(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> None:
    inertia = np.sort(model.body_inertia, axis=1)
    _check_mirrored(
        name,
        "bodies (masses, inertias, centres of mass)",
        data.xipos,
        _reflect(data.xipos),
        np.concatenate([model.body_mass[:, None], inertia], axis=1),
    )
    shape = np.concatenate(
        [
            model.geom_type[:, None],
            model.geom_size,
            model.geom_contype[:, None],
            model.geom_conaffinity[:, None],
            model.geom_friction,
        ],
        axis=1,
    )
    _check_mirrored(
        name,
        "geoms (shapes, frames, contacts, friction)",
        np.concatenate([data.geom_xpos, data.geom_xmat], axis=1),
        np.concatenate([_reflect(data.geom_xpos), _reflect_frames(data.geom_xmat)], axis=1),
        shape,
    )
    _check_mirrored(
        name,
        "sites",
        data.site_xpos,
        _reflect(data.site_xpos),
        np.concatenate([model.site_type[:, None], model.site_size], axis=1),
    )


def _check_motors(
    model: mujoco.MjModel, name: str, partner: np.ndarray, sign: np.ndarray, key: int
) -> None:
    """Raise unless each motor and its partner have mirrored ranges and equal dynamics."""
    joints = model.actuator_trnid[:, 0]
    dofs = model.jnt_dofadr[joints]

    def mirrored_range(r: np.ndarray) -> np.ndarray:
        return np.sort(r[partner] * sign[:, None], axis=1)

    ranges = (model.jnt_range[joints], model.actuator_ctrlrange, model.actuator_forcerange)
    if not all(np.allclose(mirrored_range(r), r) for r in ranges):
        raise ValueError(
            f"robot {name!r} is not left-right symmetric: joint, control or force ranges differ"
        )
    dynamics = np.concatenate(
        [
            model.dof_damping[dofs, None],
            model.dof_armature[dofs, None],
            model.jnt_stiffness[joints, None],
            model.actuator_gainprm[:, :3],
            model.actuator_biasprm[:, :3],
        ],
        axis=1,
    )
    if not np.allclose(dynamics[partner], dynamics):
        raise ValueError(
            f"robot {name!r} is not left-right symmetric: joint damping, armature, stiffness or "
            "actuator gains differ"
        )
    ctrl = model.key_ctrl[key]
    if not np.allclose(ctrl[partner] * sign, ctrl):
        raise ValueError(f"robot {name!r} is not left-right symmetric: the standing targets differ")


def motor_mirror(model: mujoco.MjModel, name: str = "robot") -> Mirror:
    """The motors' mirror map of a robot, checked in its standing keyframe.

    Each motor's partner is the motor whose joint anchor and axis line are its own reflected
    through the torso's xz plane; the sign compares the reflected rotation axis with the
    partner's axis. The check is strict: bodies (mass, principal inertias, centre of mass),
    geoms (shape, world frame, contact bits, friction) and sites must come in mirrored pairs
    (or lie on the plane), and partner motors must have mirrored ranges and equal damping,
    armature, stiffness and actuator gains.

    Args:
        model: the robot's compiled model (torso at the origin, facing +x, keyframe ``stand``,
            one hinge joint per actuator).
        name: the robot's name, for messages.

    Returns:
        The :class:`Mirror`.

    Raises:
        ValueError: naming the part that is not mirror-symmetric.
    """
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    _check_bodies_geoms_sites(model, data, name)
    joints = model.actuator_trnid[:, 0]
    anchors, axes = data.xanchor[joints], data.xaxis[joints]
    # Joints may share an anchor (a hip's yaw and roll), so match anchor and axis line.
    lines = np.concatenate([anchors, _line(axes)], axis=1)
    mirrored = np.concatenate([_reflect(anchors), _line(_reflect_axis(axes))], axis=1)
    partner = _match(mirrored, lines)
    motors = len(joints)
    if partner is None or not np.array_equal(partner[partner], np.arange(motors)):
        raise ValueError(f"robot {name!r} is not left-right symmetric: a joint has no mirror")
    sign = np.round(np.sum(_reflect_axis(axes) * axes[partner], axis=1)).astype(np.int64)
    _check_motors(model, name, partner, sign, key)
    # A constant even when called while a jitted policy is being traced.
    with jax.ensure_compile_time_eval():
        dirs = np.asarray(actions.decode(np.arange(actions.num_actions(motors)), motors))
    table = np.sum((dirs[:, partner] * sign + 1) * 3 ** np.arange(motors), axis=1)
    return Mirror(partner=partner.astype(np.int64), sign=sign, actions=table.astype(np.int32))


@functools.cache
def robot_mirror(robot: str) -> Mirror:
    """:func:`motor_mirror` of a shipped robot (one of :data:`bipedrl.ROBOTS`), cached."""
    return motor_mirror(robots.load(robot).model, robot)


def mirror_flags(flags: jax.Array, m: Mirror) -> jax.Array:
    """The paper's binary state of the mirrored robot.

    Previous actions are mirrored motor by motor; the goal's bearing (or heading error)
    ``a`` becomes ``(360 - a) mod 360``; the sideways tilt changes sign; the feet's "right
    ahead" and "left ahead" bits and the two feet's lift bits swap. Distance, forward tilt,
    feet separation, counters and the terminal flag are unchanged.

    Args:
        flags: ``(..., encoding.size(M))``, any integer or float dtype.
        m: the robot's :class:`Mirror`.

    Returns:
        The mirrored flags, same shape and dtype.
    """
    motors = len(m.partner)
    o = encoding.offsets(motors)
    dtype = flags.dtype

    def field(name: str) -> jax.Array:
        lo, hi = o[name]
        return flags[..., lo:hi]

    prev = field("previous_actions").reshape(*flags.shape[:-1], encoding.HISTORY, motors)
    prev = (prev[..., m.partner] * jnp.asarray(m.sign, dtype)).reshape(*flags.shape[:-1], -1)
    angle = jnp.mod(360 - encoding.from_binary(field("angle_away_from_goal_flag")), 360)
    tilt_y = jnp.clip(
        2 * encoding.TILT_OFFSET - encoding.from_binary(field("orientation_y_flag")), 0, 255
    )
    feet_y = field("feet_y_flag")
    feet_y = feet_y.reshape(*feet_y.shape[:-1], -1, 2)[..., ::-1].reshape(feet_y.shape)
    parts = [
        prev,
        field("dist_to_goal_flag"),
        encoding.binary(angle, 9).astype(dtype),
        field("orientation_x_flag"),
        encoding.binary(tilt_y, 8).astype(dtype),
        field("feet_x_flag"),
        feet_y,
        field("feet_z_flag")[..., ::-1],
        flags[..., o["goal_counter_state"][0] :],
    ]
    return jnp.concatenate(parts, axis=-1)


def mirror_rich(extra: jax.Array, m: Mirror) -> jax.Array:
    """The rich observation's physical extras (``encoding.RICH_EXTRAS``) of the mirrored robot.

    Joint positions, velocities and targets are mirrored motor by motor; gravity in the torso
    frame flips its y component, angular velocity its x and z components (a pseudovector);
    the goal in the heading frame flips y and the sine of the heading error changes sign.

    Args:
        extra: float ``(..., 3 * M + 10)``.
        m: the robot's :class:`Mirror`.
    """
    motors = len(m.partner)
    sign = jnp.asarray(m.sign, extra.dtype)
    joints = [extra[..., i * motors : (i + 1) * motors][..., m.partner] * sign for i in range(3)]
    flip = jnp.asarray([1, -1, 1, -1, 1, -1, 1, -1, -1, 1], extra.dtype)
    return jnp.concatenate([*joints, extra[..., 3 * motors :] * flip], axis=-1)


def mirror_obs(obs: jax.Array, m: Mirror) -> jax.Array:
    """Mirror a binary ``(..., size(M))`` or rich ``(..., size(M) + 3M + 10)`` observation."""
    n = encoding.size(len(m.partner))
    if obs.shape[-1] == n:
        return mirror_flags(obs, m)
    if obs.shape[-1] != n + 3 * len(m.partner) + 10:
        raise ValueError(
            f"an observation of {obs.shape[-1]} values is neither the binary state ({n}) nor "
            f"the rich one ({n + 3 * len(m.partner) + 10}) of a {len(m.partner)}-motor robot"
        )
    return jnp.concatenate([mirror_flags(obs[..., :n], m), mirror_rich(obs[..., n:], m)], axis=-1)


def mirror_batch(batch: replay.Batch, key: jax.Array, m: Mirror) -> replay.Batch:
    """Replace each transition of ``batch`` by its mirror image with probability 1/2.

    Rewards and discounts are unchanged (the reward is mirror-invariant).

    Args:
        batch: a sampled :class:`bipedrl.replay.Batch` of ``B`` transitions.
        key: PRNG key for the coin flips.
        m: the robot's :class:`Mirror`.
    """
    flip = jax.random.bernoulli(key, 0.5, batch.action.shape)
    pick = lambda a, b: jnp.where(flip.reshape(-1, *([1] * (a.ndim - 1))), b, a)  # noqa: E731
    return batch._replace(
        obs=pick(batch.obs, mirror_obs(batch.obs, m)),
        action=pick(batch.action, jnp.asarray(m.actions)[batch.action]),
        next_obs=pick(batch.next_obs, mirror_obs(batch.next_obs, m)),
    )


def goal_side(obs: jax.Array, motors: int) -> jax.Array:
    """Which side of the robot the goal lies on, from the binary state's goal angle.

    Args:
        obs: ``(..., D)`` binary or rich observations of a ``motors``-motor biped.
        motors: the robot's motors.

    Returns:
        int32 ``(...)``: +1 where the goal's bearing (or, once reached, its heading error) is
        to the left (0° < angle < 180°, counter-clockwise), -1 to the right, 0 dead ahead or
        behind (0° or 180°).
    """
    lo, hi = encoding.offsets(motors)["angle_away_from_goal_flag"]
    angle = encoding.from_binary(obs[..., lo:hi])
    return jnp.where((angle == 0) | (angle == 180), 0, jnp.where(angle < 180, 1, -1))


def symmetric_q(
    q_values: Callable[[Any, jax.Array], jax.Array], m: Mirror, rule: str
) -> Callable[[Any, jax.Array], jax.Array]:
    """Joint-action values that look at a state and at its mirror image.

    ``Q'(s, a)`` combines ``Q(s, a)`` with ``Q(mirror(s), mirror(a))``, the value the network
    gives the same move seen from the other side: their ``mean``, or their ``max`` (which
    lets a policy that learned to turn one way only turn the other way by acting as if it
    were its mirror image). Either rule makes the greedy policy mirror-equivariant, except at
    states that are their own mirror image (a robot standing still before a 180° turn), where
    an action and its mirror tie and the lower index wins.

    ``right`` and ``left`` choose one view instead of blending them: the mirror image's
    values wherever the goal lies on the other side (:func:`goal_side`), the state's own
    elsewhere, so the network always sees its goal on the right (or the left) or straight
    ahead or behind. A policy that learned one side well then serves both, and unlike ``max``
    it keeps one view through a turn: turning towards the goal moves the goal's bearing away
    from 180°, never across it. ``off`` returns ``q_values`` itself.

    Args:
        q_values: ``(params, obs (B, D)) -> (B, 3**M)``, e.g. ``Learner.q_values``.
        m: the robot's :class:`Mirror`.
        rule: one of :data:`Q_RULES`.

    Raises:
        ValueError: an unknown ``rule``.
    """
    _validate.choice("mirror rule", rule, Q_RULES)
    if rule == "off":
        return q_values
    table = jnp.asarray(m.actions)
    if rule in ("right", "left"):
        other = 1 if rule == "right" else -1

        def one_side(params: Any, obs: jax.Array) -> jax.Array:
            # One network pass: each row sees its chosen view, and mirrored rows' values are
            # mapped back onto this side's actions.
            flip = (goal_side(obs, len(m.partner)) == other)[:, None]
            q = q_values(params, jnp.where(flip, mirror_obs(obs, m), obs))
            return jnp.where(flip, q[:, table], q)

        return one_side
    combine = jnp.maximum if rule == "max" else lambda a, b: 0.5 * (a + b)

    def q(params: Any, obs: jax.Array) -> jax.Array:
        return combine(q_values(params, obs), q_values(params, mirror_obs(obs, m))[:, table])

    return q
