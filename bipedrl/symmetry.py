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

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedrl import _validate, actions, encoding, replay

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
    """Unit axes ``(..., 3)`` with the sign that makes the largest component positive."""
    big = np.take_along_axis(axes, np.abs(axes).argmax(axis=-1)[..., None], axis=-1)
    return axes * np.sign(big)


def _match(points: np.ndarray, targets: np.ndarray) -> np.ndarray | None:
    """For each point, the index of the target equal to it, or ``None`` if one has none."""
    d = np.linalg.norm(points[:, None, :] - targets[None, :, :], axis=-1)
    best = d.argmin(axis=1)
    return best if np.all(d[np.arange(len(points)), best] < TOLERANCE) else None


def _check_bodies_and_geoms(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> None:
    mass_pos = np.concatenate([data.xipos, model.body_mass[:, None]], axis=1)
    mirrored = np.concatenate([_reflect(data.xipos), model.body_mass[:, None]], axis=1)
    if _match(mirrored, mass_pos) is None:
        raise ValueError(
            f"robot {name!r} is not left-right symmetric: its bodies (masses, centres of mass) "
            "differ"
        )
    shape = np.concatenate(
        [model.geom_type[:, None], model.geom_size, model.geom_contype[:, None]], axis=1
    )
    geoms = np.concatenate([data.geom_xpos, shape], axis=1)
    mirrored = np.concatenate([_reflect(data.geom_xpos), shape], axis=1)
    if _match(mirrored, geoms) is None:
        raise ValueError(f"robot {name!r} is not left-right symmetric: its geoms differ")


def motor_mirror(model: mujoco.MjModel, name: str = "robot") -> Mirror:
    """The motors' mirror map of a robot, checked in its standing keyframe.

    Each motor's partner is the motor whose joint anchor is its anchor reflected through the
    torso's xz plane; the sign compares the reflected rotation axis with the partner's axis.

    Args:
        model: the robot's compiled model (torso at the origin, facing +x, keyframe ``stand``,
            one hinge joint per actuator).
        name: the robot's name, for messages.

    Returns:
        The :class:`Mirror`.

    Raises:
        ValueError: the bodies, geoms, joints, joint ranges or standing pose are not
            mirror-symmetric.
    """
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    _check_bodies_and_geoms(model, data, name)
    joints = model.actuator_trnid[:, 0]
    anchors, axes = data.xanchor[joints], data.xaxis[joints]
    # Joints may share an anchor (a hip's yaw and roll), so match anchor and axis line.
    lines = np.concatenate([anchors, _line(axes)], axis=1)
    mirrored = np.concatenate([_reflect(anchors), _line(_reflect_axis(axes))], axis=1)
    partner = _match(mirrored, lines)
    if partner is None:
        raise ValueError(f"robot {name!r} is not left-right symmetric: a joint has no mirror")
    sign = np.round(np.sum(_reflect_axis(axes) * axes[partner], axis=1)).astype(np.int64)
    ranges = model.jnt_range[joints]
    mirrored_ranges = np.sort(ranges[partner] * sign[:, None], axis=1)
    ctrl = model.key_ctrl[key]
    if not np.allclose(mirrored_ranges, ranges) or not np.allclose(ctrl[partner] * sign, ctrl):
        raise ValueError(
            f"robot {name!r} is not left-right symmetric: joint ranges or the standing targets "
            "differ"
        )
    motors = len(joints)
    all_dirs = np.asarray(actions.decode(np.arange(actions.num_actions(motors)), motors))
    mirrored_dirs = all_dirs[:, partner] * sign
    table = np.sum((mirrored_dirs + 1) * 3 ** np.arange(motors), axis=1).astype(np.int32)
    return Mirror(partner=partner.astype(np.int64), sign=sign, actions=table)


def _offsets(motors: int) -> dict[str, tuple[int, int]]:
    out, start = {}, 0
    for f in encoding.layout(motors):
        out[f.name] = (start, start + f.width)
        start += f.width
    return out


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
    o = _offsets(motors)
    dtype = flags.dtype

    def field(name: str) -> jax.Array:
        lo, hi = o[name]
        return flags[..., lo:hi]

    def number(bits: jax.Array) -> jax.Array:
        weights = 2 ** jnp.arange(bits.shape[-1] - 1, -1, -1, dtype=jnp.int32)
        return jnp.sum(bits.astype(jnp.int32) * weights, axis=-1)

    prev = field("previous_actions").reshape(*flags.shape[:-1], encoding.HISTORY, motors)
    prev = (prev[..., m.partner] * jnp.asarray(m.sign, dtype)).reshape(*flags.shape[:-1], -1)
    angle = jnp.mod(360 - number(field("angle_away_from_goal_flag")), 360)
    tilt_y = jnp.clip(2 * encoding.TILT_OFFSET - number(field("orientation_y_flag")), 0, 255)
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


#: How :func:`symmetric_q` combines a state's values with its mirror image's.
Q_RULES = ("off", "mean", "max")


def symmetric_q(
    q_values: Callable[[Any, jax.Array], jax.Array], m: Mirror, rule: str
) -> Callable[[Any, jax.Array], jax.Array]:
    """Joint-action values that look at a state and at its mirror image.

    ``Q'(s, a)`` combines ``Q(s, a)`` with ``Q(mirror(s), mirror(a))``, the value the network
    gives the same move seen from the other side: their ``mean``, or their ``max`` (which
    lets a policy that learned to turn one way only turn the other way by acting as if it
    were its mirror image). ``off`` returns ``q_values`` itself.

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
    combine = jnp.maximum if rule == "max" else lambda a, b: 0.5 * (a + b)

    def q(params: Any, obs: jax.Array) -> jax.Array:
        return combine(q_values(params, obs), q_values(params, mirror_obs(obs, m))[:, table])

    return q
