"""The stand rules: a policy holds still once it stands on its goal (with both soles down)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from bipedrl import actions, encoding
from bipedrl.policy import stand_q


def _net(params, obs):
    """A stand-in network whose best action is always 0: values ``-index`` for each state."""
    return -jnp.broadcast_to(jnp.arange(params, dtype=jnp.float32), (obs.shape[0], params))


def _state(motors: int, counter: int, lifted: tuple[int, int], extra: int = 0) -> np.ndarray:
    """A flag vector (plus ``extra`` rich inputs) with the goal counter and soles set."""
    fields = encoding.offsets(motors)
    obs = np.zeros(encoding.size(motors) + extra, np.float32)
    c0, c1 = fields["goal_counter_state"]
    obs[c0:c1] = np.asarray(encoding.binary(counter, c1 - c0))
    f0, f1 = fields["feet_z_flag"]
    obs[f0:f1] = lifted
    return obs


@pytest.mark.parametrize(("motors", "extra"), [(4, 0), (6, 28)])
def test_hold_stops_on_the_goal_only_with_both_soles_down(motors, extra):
    n = actions.num_actions(motors)
    q = stand_q(_net, motors, "hold")
    obs = np.stack(
        [
            _state(motors, 0, (0, 0), extra),  # walking: not on the goal yet
            _state(motors, 1, (0, 0), extra),  # first action on the goal, feet down
            _state(motors, 17, (0, 0), extra),
            _state(motors, 5, (1, 0), extra),  # on the goal with the right sole in the air
            _state(motors, 5, (0, 1), extra),
        ]
    )
    values = np.asarray(q(n, jnp.asarray(obs)))
    np.testing.assert_array_equal(
        values.argmax(-1), [0, actions.hold(motors), actions.hold(motors), 0, 0]
    )
    free = np.asarray(_net(n, jnp.asarray(obs)))
    np.testing.assert_array_equal(values[[0, 3, 4]], free[[0, 3, 4]])
    hold = actions.hold(motors)
    assert values[1, hold] == free[1, hold], "the hold action keeps its own value"
    assert np.all(np.isneginf(np.delete(values[1:3], hold, axis=-1)))


@pytest.mark.parametrize(("motors", "extra"), [(4, 0), (6, 28)])
def test_still_holds_on_the_goal_whatever_the_soles(motors, extra):
    n = actions.num_actions(motors)
    hold = actions.hold(motors)
    q = stand_q(_net, motors, "still")
    obs = np.stack(
        [
            _state(motors, 0, (1, 0), extra),  # walking with a sole in the air: the network
            _state(motors, 1, (0, 0), extra),
            _state(motors, 5, (1, 0), extra),  # on the goal with a sole in the air: held too
            _state(motors, 9, (1, 1), extra),
        ]
    )
    values = np.asarray(q(n, jnp.asarray(obs)))
    np.testing.assert_array_equal(values.argmax(-1), [0, hold, hold, hold])
    free = np.asarray(_net(n, jnp.asarray(obs)))
    np.testing.assert_array_equal(values[0], free[0])
    np.testing.assert_array_equal(values[1:, hold], free[1:, hold])
    assert np.all(np.isneginf(np.delete(values[1:], hold, axis=-1)))


def test_stand_off_is_the_network_itself_and_bad_rules_are_refused():
    assert stand_q(_net, 4, "off") is _net
    with pytest.raises(
        ValueError, match="stand rule='sit' is not allowed; choose one of: 'off', 'hold', 'still'"
    ):
        stand_q(_net, 4, "sit")
    for rule in ("hold", "still"):
        with pytest.raises(ValueError, match="no motors"):
            stand_q(_net, 0, rule)
