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
the other side: swap the legs' motors and negate the yaw and roll directions.
"""

from __future__ import annotations

import numpy as np

from bipedrl import _validate, actions

#: Behaviour names, in the order the environment lists them.
BEHAVIOURS: tuple[str, ...] = ("forward", "backward", "left", "right", "turn_left", "turn_right")

