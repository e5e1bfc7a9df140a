"""Tasks: sets of goals ``(x_m, y_m, heading_deg)``, one sampled at random per episode.

The robot starts at the origin facing +x (heading 0); +y is to its left, headings are
counter-clockwise. A goal is reached when the torso is within ``env.reach_radius`` of its
position and, for tasks that hold a heading, within ``env.heading_tolerance_deg`` of its heading;
it is achieved after ``env.goal_hold_steps`` consecutive stable actions there. ``balance`` is
achieved by lasting the whole episode without a fall.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from bipedrl import _validate
from bipedrl.env_config import TASK_NAMES, EnvConfig

_SIDE = 1.4 / math.sqrt(2.0)


class Task(NamedTuple):
    """A task: its goals and how success is judged.

    Attributes:
        name: task name.
        goals: ``(G, 3)`` float32 rows of ``(x_m, y_m, heading_deg)``.
        check_heading: success also needs the goal's heading.
        survive: success is lasting the episode without a fall (no goal position to reach).
    """

    name: str
    goals: np.ndarray
    check_heading: bool
    survive: bool


_GOALS: dict[str, tuple[tuple[tuple[float, float, float], ...], bool, bool]] = {
    "balance": (((0.0, 0.0, 0.0),), True, True),
    "front": (((0.25, 0.0, 0.0),), False, False),
    "far": (((1.0, 0.0, 0.0),), False, False),
    "side": (((_SIDE, _SIDE, 45.0), (_SIDE, -_SIDE, -45.0)), False, False),
    "three": (((1.0, 0.0, 0.0), (_SIDE, _SIDE, 45.0), (_SIDE, -_SIDE, -45.0)), False, False),
    "front_back": (((0.5, 0.0, 0.0), (-0.5, 0.0, 0.0)), True, False),
    "sideways": (((0.0, 0.4, 0.0), (0.0, -0.4, 0.0)), True, False),
    "turn": (((0.0, 0.0, 90.0), (0.0, 0.0, -90.0), (0.0, 0.0, 180.0)), True, False),
}

#: Names of the built-in tasks (``custom`` takes ``env.goals``).
TASKS: tuple[str, ...] = tuple(_GOALS)


def make_task(cfg: EnvConfig) -> Task:
    """The task of an environment config; ``cfg.goals``, when given, replace the goals."""
    _validate.choice("env.task", cfg.task, TASK_NAMES)
    if cfg.task == "custom":
        goals, check_heading, survive = cfg.goals, True, False
    else:
        goals, check_heading, survive = _GOALS[cfg.task]
        goals = cfg.goals or goals
    return Task(cfg.task, np.asarray(goals, np.float32).reshape(-1, 3), check_heading, survive)
