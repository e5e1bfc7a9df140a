"""Scripted open-loop gaits: one period of joint actions per robot and behaviour.

Each gait is written as a list of *phases*. A phase says how many action steps each motor's
target moves (signed) and how many hold actions follow; it expands into direction rows where
every motor moves one ``action_step`` per action until it has done its share, and each row is
one joint action built with :func:`bipedrl.actions.encode`. Motor order is the ``<actuator>``
order of the robot's MJCF (see ``docs/robots.md``).

These are the behaviours the agent learns; the tests check that each gait, run open loop on
:mod:`bipedrl.reference`, moves the robot the way it is named.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bipedrl import _validate, actions

#: Behaviour names, in the order the environment lists them.
BEHAVIOURS: tuple[str, ...] = ("forward", "backward", "left", "right", "turn_left", "turn_right")

Phase = tuple[Sequence[int], int]


def _rows(phases: Sequence[Phase]) -> np.ndarray:
    """Expand phases into one period of joint-action indices.

    Args:
        phases: ``(moves, hold)`` pairs; ``moves`` is ``(M,)`` signed step counts per motor,
            ``hold`` the number of hold actions appended after the moves.

    Returns:
        int64 array ``(T,)`` of joint-action indices.
    """
    out: list[int] = []
    for moves, hold in phases:
        m = np.asarray(moves, dtype=np.int64)
        for i in range(int(np.abs(m).max(initial=0))):
            out.append(actions.encode(np.where(np.abs(m) > i, np.sign(m), 0)))
        out.extend([actions.hold(m.size)] * hold)
    return np.asarray(out, dtype=np.int64)


GAITS: dict[str, dict[str, np.ndarray]] = {}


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
    period = GAITS[robot][behaviour]
    return np.resize(period, n).astype(np.int64)
