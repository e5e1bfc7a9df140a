"""The scripted gaits of :mod:`bipedrl.gaits` move each robot the way they are named."""

from __future__ import annotations

import numpy as np
import pytest

from bipedrl import gaits, reference, robots

STEPS = 500
MIN_MOVE = 0.25  # metres
MIN_TURN = np.deg2rad(45.0)
MAX_HEADING = np.deg2rad(20.0)
MAX_TURN_DRIFT = 0.15  # metres
DIRECTION = {"forward": (0, 1), "backward": (0, -1), "left": (1, 1), "right": (1, -1)}


CASES = [(r, b) for r in robots.ROBOTS for b in gaits.BEHAVIOURS]


@pytest.mark.parametrize(("robot", "behaviour"), CASES)
def test_gait(robot: str, behaviour: str) -> None:
    traj = reference.rollout(robot, gaits.gait_actions(robot, behaviour, STEPS))
    assert not traj.fallen.any()
    start = robots.load(robot).stand_qpos[:3]
    moved = traj.torso_pos[:, :2] - start[:2]
    if behaviour in DIRECTION:
        axis, sign = DIRECTION[behaviour]
        assert sign * moved[-1, axis] >= MIN_MOVE
        assert np.abs(traj.yaw).max() <= MAX_HEADING
    else:
        sign = 1 if behaviour == "turn_left" else -1
        assert sign * traj.yaw[-1] >= MIN_TURN
        assert np.linalg.norm(moved, axis=1).max() <= MAX_TURN_DRIFT


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_gait_tables(robot: str) -> None:
    assert set(gaits.GAITS[robot]) == set(gaits.BEHAVIOURS)
    n = 3 ** robots.load(robot).motors
    for behaviour, period in gaits.GAITS[robot].items():
        assert period.dtype.kind == "i" and period.ndim == 1 and period.size > 0, behaviour
        assert period.min() >= 0 and period.max() < n
        tiled = gaits.gait_actions(robot, behaviour, 2 * period.size + 3)
        assert tiled.shape == (2 * period.size + 3,)
        np.testing.assert_array_equal(tiled[: period.size], period)


def test_gait_actions_validates_names() -> None:
    with pytest.raises(ValueError, match="biped4"):
        gaits.gait_actions("biped9", "forward", 10)
    with pytest.raises(ValueError, match="turn_left"):
        gaits.gait_actions("biped4", "moonwalk", 10)
    with pytest.raises(ValueError):
        gaits.gait_actions("biped4", "forward", -1)
