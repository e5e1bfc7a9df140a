"""The paper's state flags: its own examples, widths and value sets."""

from __future__ import annotations

import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bipedrl import encoding


def test_angle_flag_paper_example():
    np.testing.assert_array_equal(encoding.angle_flag(360), [1, 0, 1, 1, 0, 1, 0, 0, 0])


@pytest.mark.parametrize(
    ("dist", "flag"),
    [
        (0.3, [1, 0, 0, 0]),
        (0.22, [0, 1, 0, 0]),
        (0.17, [0, 0, 1, 0]),
        (0.12, [0, 0, 0, 1]),
        (0.05, [0, 0, 0, 0]),
        (0.0, [0, 0, 0, 0]),
    ],
)
def test_dist_to_goal_flag(dist, flag):
    np.testing.assert_array_equal(encoding.dist_to_goal_flag(dist), flag)


@pytest.mark.parametrize(
    ("right_ahead", "flag"),
    [
        (0.25, [1, 0, 0, 0, 0, 0]),
        (-0.25, [0, 1, 0, 0, 0, 0]),
        (0.1, [0, 0, 1, 0, 0, 0]),
        (-0.1, [0, 0, 0, 1, 0, 0]),
        (0.03, [0, 0, 0, 0, 1, 0]),
        (-0.03, [0, 0, 0, 0, 0, 1]),
        (0.0, [0, 0, 0, 0, 0, 0]),
    ],
)
def test_feet_y_flag(right_ahead, flag):
    np.testing.assert_array_equal(encoding.feet_y_flag(right_ahead), flag)


def test_binary_rounds_and_clips():
    np.testing.assert_array_equal(encoding.binary(5.4, 4), [0, 1, 0, 1])
    np.testing.assert_array_equal(encoding.binary(-3, 3), [0, 0, 0])
    np.testing.assert_array_equal(encoding.binary(99, 3), [1, 1, 1])
    np.testing.assert_array_equal(encoding.binary(jnp.array([1, 2]), 2), [[0, 1], [1, 0]])


def test_feet_x_and_tilt_and_z():
    np.testing.assert_array_equal(encoding.feet_x_flag(0.0), [0, 0, 0, 0])
    np.testing.assert_array_equal(encoding.feet_x_flag(1.0), [1, 1, 1, 1])
    np.testing.assert_array_equal(encoding.tilt_flag(0.0), encoding.binary(128, 8))
    np.testing.assert_array_equal(encoding.tilt_flag(-10.2), encoding.binary(118, 8))
    np.testing.assert_array_equal(encoding.feet_z_flag(jnp.array([0.0, 0.05]), 0.01), [0, 1])


@pytest.mark.parametrize(("motors", "size"), [(4, 96), (6, 116)])
def test_sizes(motors, size):
    assert encoding.size(motors) == size


def _quantities(motors, values):
    (dist, angle, tx, ty, sep, ahead, hr, hl, counter, steps, term, prev) = values
    return encoding.Quantities(
        prev_dirs=jnp.asarray(np.reshape(prev, (encoding.HISTORY, motors))),
        dist_m=dist,
        angle_deg=angle,
        tilt_x_deg=tx,
        tilt_y_deg=ty,
        feet_sep_m=sep,
        right_ahead_m=ahead,
        sole_height_m=jnp.array([hr, hl]),
        goal_counter=counter,
        steps=steps,
        terminal=term,
    )


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(
    motors=st.sampled_from([4, 6]),
    scalars=st.tuples(
        finite,
        finite,
        finite,
        finite,
        finite,
        finite,
        finite,
        finite,
        st.integers(0, 100),
        st.integers(0, 600),
        st.booleans(),
    ),
    data=st.data(),
)
def test_encode_any_finite_input_gives_valid_flags(motors, scalars, data):
    prev = data.draw(
        st.lists(st.sampled_from([-1, 0, 1]), min_size=10 * motors, max_size=10 * motors)
    )
    obs = np.asarray(encoding.encode(_quantities(motors, (*scalars, prev)), 0.01))
    assert obs.shape == (encoding.size(motors),)
    assert obs.dtype == np.int8
    np.testing.assert_array_equal(obs[: 10 * motors], prev)
    assert set(np.unique(obs[10 * motors :])) <= {0, 1}


def test_docs_page_is_generated_from_the_layout():
    page = pathlib.Path(__file__).parent.parent / "docs" / "observation.md"
    assert page.read_text() == encoding.layout_markdown(), (
        "docs/observation.md is stale: run python -m bipedrl.encoding > docs/observation.md"
    )
