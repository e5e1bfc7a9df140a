"""Scripted open-loop gaits: one period of joint actions per robot and behaviour.

Each gait is a table of per-motor direction rows (-1 lower, 0 hold, +1 raise the motor's
target by ``action_step``), one row per 0.1 s action, in the robot's motor order (the
``<actuator>`` order of its MJCF, named above each table). Rows become joint-action indices
with :func:`bipedrl.actions.encode`.

The periods were found by a cross-entropy search over 16-row direction tables on
:mod:`bipedrl.reference` (scored on displacement, heading, drift, falls, with and without
reset noise) and then checked with the tests; they are open loop and exploit stance-foot
friction (the unloaded foot slides), see ``docs/robots.md``. The robots are mirror-symmetric
about their sagittal plane, so ``right``/``turn_right`` (or ``left``) are the mirror images of
the other side: swap the legs' motors and negate the yaw and roll directions. They are also
symmetric front to back, so ``forward`` is ``backward`` with the hip yaws negated; biped6's
backward period is followed by its mirror image so that its heading drift cancels.
"""

from __future__ import annotations

import numpy as np

from bipedrl import _validate, actions

#: Behaviour names, in the order the environment lists them.
BEHAVIOURS: tuple[str, ...] = ("forward", "backward", "left", "right", "turn_left", "turn_right")

# fmt: off
# biped4 motors: r_hip_yaw, r_ankle_roll, l_hip_yaw, l_ankle_roll.
_BIPED4_BACKWARD = (
        (+1,  0, -1, -1),
        ( 0,  0, +1, -1),
        (+1, +1,  0, -1),
        ( 0,  0,  0, -1),
        ( 0, +1, +1,  0),
        (+1,  0, -1,  0),
        ( 0,  0, -1, -1),
        (-1, +1, -1, +1),
        ( 0,  0,  0, -1),
        ( 0, +1, +1, -1),
        ( 0, +1, -1, +1),
        (-1, +1,  0,  0),
        (+1,  0,  0, -1),
        (+1,  0,  0, -1),
        ( 0,  0,  0, -1),
        ( 0, +1, +1, -1),
)
_BIPED4_RIGHT = (
        (-1, +1, -1, -1),
        (+1, +1,  0, -1),
        (-1,  0, +1, -1),
        (-1,  0,  0,  0),
        (-1, +1, -1,  0),
        (-1,  0, +1, -1),
        ( 0, +1, -1, -1),
        (-1,  0,  0,  0),
        (-1,  0, -1, -1),
        (+1,  0,  0, -1),
        (+1, +1, +1, -1),
        ( 0, -1, -1, +1),
        (-1, +1, +1, +1),
        (-1, +1, -1, -1),
        (+1, -1, +1, -1),
        ( 0, +1, +1, -1),
)
_BIPED4_TURN_LEFT = (
        (-1, +1, +1,  0),
        (-1, +1, -1,  0),
        (+1, -1, -1, -1),
        ( 0, +1, -1, -1),
        (-1,  0, +1,  0),
        (+1,  0, -1,  0),
        (-1, +1,  0,  0),
        ( 0,  0, -1, -1),
        (-1,  0,  0, -1),
        (-1,  0,  0,  0),
        (-1,  0,  0, -1),
        ( 0,  0, -1,  0),
        (+1, +1, -1, -1),
        ( 0,  0,  0, -1),
        (-1, -1, +1, +1),
        (+1, +1, -1, +1),
)

# biped6 motors: r_hip_yaw, r_hip_roll, r_ankle_roll, l_hip_yaw, l_hip_roll, l_ankle_roll.
_BIPED6_BACKWARD = (
        (-1,  0, +1, -1,  0, -1),
        (+1,  0, +1,  0,  0, -1),
        (-1,  0,  0, +1,  0, -1),
        (-1,  0,  0,  0,  0,  0),
        (-1,  0, +1, -1,  0,  0),
        (-1,  0,  0, +1,  0, -1),
        ( 0,  0, +1, -1,  0, -1),
        (-1,  0,  0,  0,  0,  0),
        (-1,  0,  0, -1,  0, -1),
        (+1,  0,  0,  0,  0, -1),
        (+1,  0, +1, +1,  0, -1),
        ( 0,  0, -1, -1,  0, +1),
        (-1,  0, +1, +1,  0, +1),
        (-1,  0, +1, -1,  0, -1),
        (+1,  0, -1, +1,  0, -1),
        ( 0,  0, +1, +1,  0, -1),
)
_BIPED6_LEFT = (
        ( 0, -1, +1, -1, +1, +1),
        (-1, -1,  0, -1, +1, -1),
        ( 0,  0,  0, +1,  0, -1),
        ( 0, -1, +1, -1,  0, +1),
        ( 0, -1, +1, +1, +1, -1),
        ( 0,  0,  0,  0, +1, +1),
        ( 0, -1, +1,  0,  0, +1),
        (-1, -1, +1,  0,  0,  0),
        (+1, +1, +1,  0, +1,  0),
        (+1, +1,  0, +1, +1,  0),
        ( 0,  0, +1, +1,  0,  0),
        (-1, -1,  0, -1, +1, +1),
        (-1, +1, -1, +1, -1,  0),
        (-1, -1, +1, -1,  0,  0),
        (-1, -1, +1, -1, +1, +1),
        (-1, +1, +1, -1, +1, +1),
)
_BIPED6_TURN_LEFT = (
        ( 0, -1, -1, +1, +1,  0),
        (+1, +1, +1,  0, +1,  0),
        ( 0, -1, +1, -1, +1, -1),
        (+1, +1, +1,  0, -1, -1),
        (+1, -1,  0,  0,  0,  0),
        ( 0,  0,  0, -1, -1,  0),
        ( 0,  0,  0, +1, +1,  0),
        (+1, -1,  0,  0,  0, +1),
        ( 0, -1,  0,  0,  0,  0),
        (-1,  0, +1, +1, +1,  0),
        ( 0, -1, +1,  0,  0, -1),
        ( 0, -1, -1,  0, +1, +1),
        (+1, -1,  0,  0, -1, +1),
        ( 0, +1, -1, -1, +1, +1),
        ( 0, +1, -1, +1,  0, +1),
        (-1, -1,  0,  0, -1, -1),
)
# fmt: on

#: Robot -> (permutation of motors, sign) that maps a gait onto its mirror image.
_MIRROR: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "biped4": ((2, 3, 0, 1), (-1, -1, -1, -1)),
    "biped6": ((3, 4, 5, 0, 1, 2), (-1, -1, -1, -1, -1, -1)),
}


def _mirror(robot: str, rows: tuple[tuple[int, ...], ...]) -> tuple[tuple[int, ...], ...]:
    """Mirror direction rows about the sagittal plane (legs swapped, yaw and roll negated)."""
    perm, sign = _MIRROR[robot]
    return tuple(tuple(r[p] * s for p, s in zip(perm, sign, strict=True)) for r in rows)


#: Robot -> motors whose direction flips under a fore-aft mirror (the hip yaws).
_YAW: dict[str, tuple[int, ...]] = {"biped4": (0, 2), "biped6": (0, 3)}


def _reverse(robot: str, rows: tuple[tuple[int, ...], ...]) -> tuple[tuple[int, ...], ...]:
    """Mirror direction rows fore-aft: the robot is symmetric front/back, so negating the hip
    yaws turns a backward gait into a forward one (ankle and hip rolls are unchanged)."""
    yaw = _YAW[robot]
    return tuple(tuple(-d if i in yaw else d for i, d in enumerate(r)) for r in rows)


def _both_sides(robot: str, rows: tuple[tuple[int, ...], ...]) -> tuple[tuple[int, ...], ...]:
    """A period followed by its sagittal mirror image, so heading drift cancels each cycle."""
    return rows + _mirror(robot, rows)


def _encode(rows: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """Direction rows ``(T, M)`` -> int64 joint-action indices ``(T,)``."""
    return np.array([actions.encode(r) for r in rows], dtype=np.int64)


def _table(robot: str, rows: dict[str, tuple[tuple[int, ...], ...]]) -> dict[str, np.ndarray]:
    full = dict(rows)
    for a, b in (("left", "right"), ("turn_left", "turn_right")):
        if a not in full:
            full[a] = _mirror(robot, full[b])
        if b not in full:
            full[b] = _mirror(robot, full[a])
    return {behaviour: _encode(full[behaviour]) for behaviour in BEHAVIOURS}


#: Robot -> behaviour -> one period of joint-action indices (int64 array).
GAITS: dict[str, dict[str, np.ndarray]] = {
    "biped4": _table(
        "biped4",
        {
            "forward": _reverse("biped4", _BIPED4_BACKWARD),
            "backward": _BIPED4_BACKWARD,
            "right": _BIPED4_RIGHT,
            "turn_left": _BIPED4_TURN_LEFT,
        },
    ),
    "biped6": _table(
        "biped6",
        {
            "forward": _reverse("biped6", _both_sides("biped6", _BIPED6_BACKWARD)),
            "backward": _both_sides("biped6", _BIPED6_BACKWARD),
            "left": _BIPED6_LEFT,
            "turn_left": _BIPED6_TURN_LEFT,
        },
    ),
}


def gait_actions(robot: str, behaviour: str, n: int) -> np.ndarray:
    """The gait ``behaviour`` of ``robot`` tiled to ``n`` actions.

    Args:
        robot: robot name, a key of :data:`GAITS`.
        behaviour: one of :data:`BEHAVIOURS`.
        n: number of actions, ``>= 0``.

    Returns:
        int64 array ``(n,)`` of joint-action indices, the period repeated from its start.
    """
    _validate.choice("robot", robot, tuple(GAITS))
    _validate.choice("behaviour", behaviour, BEHAVIOURS)
    _validate.number("n", n, low=0, integer=True)
    return np.resize(GAITS[robot][behaviour], n).astype(np.int64)
