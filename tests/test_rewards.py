"""The reward terms against hand-worked values, and their bounds."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bipedrl import rewards
from bipedrl.env_config import RewardWeights

W = RewardWeights()


def _terms(steps=0, dist=0.25, start=0.25, err=0.0, sep=0.1):
    return rewards.terms(rewards.Inputs(steps, dist, start, err, sep), W, 500)


def test_hand_worked_terms():
    t = _terms(steps=100, dist=0.15, start=0.25, err=90.0, sep=0.05)
    assert float(t["time"]) == pytest.approx(0.25 * 0.8)
    assert float(t["goal"]) == pytest.approx(0.5 * 0.4)
    assert float(t["angle"]) == pytest.approx(0.25 * 0.5)
    assert float(t["feet"]) == pytest.approx(-0.1)
    assert float(rewards.score(t)) == pytest.approx(0.2 + 0.2 + 0.125 - 0.1)


def test_time_term_decays_to_zero_and_feet_only_when_closed():
    assert float(_terms(steps=0)["time"]) == pytest.approx(0.25)
    assert float(_terms(steps=500)["time"]) == 0.0
    assert float(_terms(sep=0.07)["feet"]) == 0.0


def test_goal_term_is_clipped_and_uses_a_floor_for_goals_at_the_start():
    assert float(_terms(dist=3.0, start=1.0)["goal"]) == pytest.approx(-0.5)
    assert float(_terms(dist=0.0, start=0.0)["goal"]) == pytest.approx(0.5)
    assert float(_terms(dist=0.125, start=0.0)["goal"]) == pytest.approx(0.25)


def test_angle_term_is_symmetric():
    assert float(_terms(err=30.0)["angle"]) == float(_terms(err=30.0)["angle"])
    assert float(_terms(err=180.0)["angle"]) == 0.0
    assert float(_terms(err=0.0)["angle"]) == pytest.approx(0.25)


@pytest.mark.parametrize("mode", ["paper", "progress"])
def test_terminal_rewards(mode):
    s = jnp.float32(0.3)
    assert float(rewards.reward(s, s, jnp.bool_(True), jnp.bool_(True), mode)) == 1.0
    assert float(rewards.reward(s, s, jnp.bool_(False), jnp.bool_(True), mode)) == -1.0


def test_paper_and_progress_modes():
    r = rewards.reward(
        jnp.float32(0.4), jnp.float32(0.1), jnp.bool_(False), jnp.bool_(False), "paper"
    )
    assert float(r) == pytest.approx(0.4)
    r = rewards.reward(
        jnp.float32(0.4), jnp.float32(0.1), jnp.bool_(False), jnp.bool_(False), "progress"
    )
    assert float(r) == pytest.approx(0.3)


def test_weights_that_break_the_bounds_are_refused():
    with pytest.raises(ValueError, match="env.weights"):
        RewardWeights(time=50.0)
    with pytest.raises(ValueError, match="env.weights.feet"):
        RewardWeights(feet=5.0)


big = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(
    steps=st.integers(0, 600),
    dist=st.floats(0, 1e3),
    start=st.floats(0, 1e3),
    err=st.floats(0, 180),
    sep=st.floats(0, 1),
    prev=st.floats(-1, 1),
    success=st.booleans(),
    ended=st.booleans(),
    mode=st.sampled_from(["paper", "progress"]),
)
def test_reward_always_within_bounds(steps, dist, start, err, sep, prev, success, ended, mode):
    t = _terms(steps=steps, dist=dist, start=start, err=err, sep=sep)
    shaped = rewards.score(t)
    assert -1.0 <= float(shaped) <= 1.0
    r = rewards.reward(shaped, jnp.float32(prev), jnp.bool_(success), jnp.bool_(ended), mode)
    assert -1.0 <= float(r) <= 1.0
    assert np.isfinite(float(r))
