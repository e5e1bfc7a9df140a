"""The paper's state: physical quantities -> a vector of flags, as pure jittable functions.

Every field below is in the paper's order and width. Bits are written most significant
first. The previous actions are ternary (-1/0/+1), every other element is 0 or 1; the whole
vector fits ``int8``. :data:`LAYOUT` is the single source of the layout table; the docs page
``docs/observation.md`` is generated from it (``python -m bipedrl.encoding``), and a test keeps
the two equal.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

#: Number of previous actions in the state (the paper's 10).
HISTORY = 10
#: Lower edges of the distance bands, metres: one bit per band, all zero once reached.
DIST_BANDS = (0.25, 0.20, 0.15, 0.10)
#: Tilt encoding: offset binary at 1 degree, ``code = round(deg) + TILT_OFFSET`` in [0, 255].
TILT_OFFSET = 128
#: Feet side separation range, metres (the paper's 6 cm to 40 cm), over 16 levels.
FEET_X_RANGE = (0.06, 0.40)
#: Lower edges of the fore-aft feet bands, metres: (right, left) bit pairs, largest first.
FEET_Y_BANDS = (0.20, 0.06, 0.02)


class Field(NamedTuple):
    """One field of the state vector: its name, width and what its values mean."""

    name: str
    width: int
    meaning: str


def layout(motors: int) -> tuple[Field, ...]:
    """The state layout for a robot with ``motors`` motors (96 inputs for 4, 116 for 6)."""
    d = ", ".join(f"> {b:g} m" for b in DIST_BANDS)
    y = ", ".join(f"> {b * 100:g} cm" for b in FEET_Y_BANDS)
    return (
        Field(
            "previous_actions",
            HISTORY * motors,
            f"last {HISTORY} actions, newest first, {motors} values each in {{-1, 0, +1}}",
        ),
        Field(
            "dist_to_goal_flag",
            len(DIST_BANDS),
            f"one-hot band of the distance to the goal ({d}); all zero within {DIST_BANDS[-1]:g} m",
        ),
        Field(
            "angle_away_from_goal_flag",
            9,
            "bearing of the goal from the robot's heading, counter-clockwise, rounded to "
            "whole degrees in [0, 360), as a 9-bit number; once the goal position is reached, "
            "the error to the goal's heading instead",
        ),
        Field(
            "orientation_x_flag",
            8,
            f"forward (+) / backward (-) tilt of the torso, whole degrees + {TILT_OFFSET}, "
            "clipped to [0, 255]",
        ),
        Field(
            "orientation_y_flag",
            8,
            f"right (+) / left (-) tilt of the torso, whole degrees + {TILT_OFFSET}, "
            "clipped to [0, 255]",
        ),
        Field(
            "feet_x_flag",
            4,
            f"side separation of the sole centres, clipped to {FEET_X_RANGE[0] * 100:g}-"
            f"{FEET_X_RANGE[1] * 100:g} cm, in 16 equal levels",
        ),
        Field(
            "feet_y_flag",
            6,
            f"which foot is ahead and by how much: bit pairs (right ahead, left ahead) for "
            f"bands {y}, one bit set at most; all zero when level",
        ),
        Field("feet_z_flag", 2, "right, left: 1 when that sole is off the ground"),
        Field("goal_counter_state", 5, "consecutive actions held stable on the goal (max 31)"),
        Field("num_moves_state", 9, "actions taken this episode (max 511)"),
        Field("terminal_flag", 1, "1 when the episode has ended (goal, fall or timeout)"),
    )


def size(motors: int) -> int:
    """Length of the state vector."""
    return sum(f.width for f in layout(motors))


def offsets(motors: int) -> dict[str, tuple[int, int]]:
    """Field name -> ``(start, stop)`` of its slice of the state vector."""
    out, start = {}, 0
    for f in layout(motors):
        out[f.name] = (start, start + f.width)
        start += f.width
    return out


def binary(value: jax.Array | float, bits: int) -> jax.Array:
    """Round ``value`` to an integer, clip it to ``[0, 2**bits - 1]`` and write its bits.

    Args:
        value: array of any shape ``S``.
        bits: number of bits (static).

    Returns:
        int8 array ``S + (bits,)``, most significant bit first.
    """
    v = jnp.clip(jnp.round(jnp.asarray(value, jnp.float32)), 0, 2**bits - 1).astype(jnp.int32)
    shifts = jnp.arange(bits - 1, -1, -1, dtype=jnp.int32)
    return ((v[..., None] >> shifts) & 1).astype(jnp.int8)


def from_binary(bits: jax.Array) -> jax.Array:
    """The inverse of :func:`binary`: bits ``S + (n,)``, most significant first -> int32 ``S``."""
    weights = 2 ** jnp.arange(bits.shape[-1] - 1, -1, -1, dtype=jnp.int32)
    return jnp.sum(bits.astype(jnp.int32) * weights, axis=-1)


def dist_to_goal_flag(dist_m: jax.Array | float) -> jax.Array:
    """Distance to the goal, metres -> 4-bit one-hot band (all zero once within the last band)."""
    d = jnp.asarray(dist_m, jnp.float32)[..., None]
    edges = jnp.asarray(DIST_BANDS, jnp.float32)
    above = d > edges
    upper = jnp.concatenate([jnp.zeros_like(above[..., :1]), above[..., :-1]], axis=-1)
    return (above & ~upper).astype(jnp.int8)


def angle_flag(degrees: jax.Array | float) -> jax.Array:
    """Angle in degrees -> 9-bit number (``angle_flag(360)`` is ``[1,0,1,1,0,1,0,0,0]``)."""
    return binary(degrees, 9)


def tilt_flag(degrees: jax.Array | float) -> jax.Array:
    """Signed tilt in degrees -> 8-bit offset binary."""
    # Round before the offset: float32 is coarser above 128 than below, so rounding
    # ``t + 128`` would encode +t and -t asymmetrically near half degrees.
    return binary(jnp.round(jnp.asarray(degrees, jnp.float32)) + TILT_OFFSET, 8)


def feet_x_flag(separation_m: jax.Array | float) -> jax.Array:
    """Side separation of the feet, metres -> 4-bit level over :data:`FEET_X_RANGE`."""
    lo, hi = FEET_X_RANGE
    frac = (jnp.clip(jnp.asarray(separation_m, jnp.float32), lo, hi) - lo) / (hi - lo)
    return binary(frac * 15.0, 4)


def feet_y_flag(right_ahead_m: jax.Array | float) -> jax.Array:
    """How far the right foot is ahead of the left (negative: left ahead), metres -> 6 bits."""
    dy = jnp.asarray(right_ahead_m, jnp.float32)[..., None]
    edges = jnp.asarray(FEET_Y_BANDS, jnp.float32)
    mag = jnp.abs(dy)
    band = (mag > edges) & jnp.concatenate(
        [jnp.ones_like(mag > edges)[..., :1], ~(mag > edges)[..., :-1]], axis=-1
    )
    right = band & (dy > 0)
    left = band & (dy < 0)
    return jnp.stack([right, left], axis=-1).reshape(*band.shape[:-1], -1).astype(jnp.int8)


def feet_z_flag(sole_height_m: jax.Array, lift_m: float) -> jax.Array:
    """Sole heights ``(..., 2)`` (right, left), metres -> 1 where the foot is off the ground."""
    return (jnp.asarray(sole_height_m) > lift_m).astype(jnp.int8)


class Quantities(NamedTuple):
    """Physical and task quantities the state is made from (one robot; add leading axes freely).

    Attributes:
        prev_dirs: ``(HISTORY, M)`` int, previous actions newest first, -1/0/+1.
        dist_m: distance from the torso to the goal on the ground, metres.
        angle_deg: the angle flag's value in [0, 360), degrees.
        tilt_x_deg: forward tilt, degrees.
        tilt_y_deg: rightward tilt, degrees.
        feet_sep_m: side separation of the soles, metres.
        right_ahead_m: how far the right sole is ahead of the left along the heading, metres.
        sole_height_m: ``(2,)`` right and left sole heights above the floor, metres.
        goal_counter: actions held stable on the goal.
        steps: actions taken this episode.
        terminal: whether the episode has ended.
    """

    prev_dirs: jax.Array
    dist_m: jax.Array
    angle_deg: jax.Array
    tilt_x_deg: jax.Array
    tilt_y_deg: jax.Array
    feet_sep_m: jax.Array
    right_ahead_m: jax.Array
    sole_height_m: jax.Array
    goal_counter: jax.Array
    steps: jax.Array
    terminal: jax.Array


def encode(q: Quantities, lift_m: float) -> jax.Array:
    """The paper's state vector for one robot.

    Args:
        q: the quantities (unbatched; ``vmap`` for batches).
        lift_m: sole height above which a foot counts as off the ground, metres.

    Returns:
        int8 ``(size(M),)`` in the order of :func:`layout`.
    """
    return jnp.concatenate(
        [
            jnp.asarray(q.prev_dirs, jnp.int8).reshape(-1),
            dist_to_goal_flag(q.dist_m),
            angle_flag(q.angle_deg),
            tilt_flag(q.tilt_x_deg),
            tilt_flag(q.tilt_y_deg),
            feet_x_flag(q.feet_sep_m),
            feet_y_flag(q.right_ahead_m),
            feet_z_flag(q.sole_height_m, lift_m),
            binary(q.goal_counter, 5),
            binary(q.steps, 9),
            jnp.asarray(q.terminal, jnp.int8).reshape(1),
        ]
    )


def layout_markdown() -> str:
    """The docs page ``docs/observation.md``, generated from :func:`layout`."""
    lines = [
        "# Observation",
        "",
        "Generated by `python -m bipedrl.encoding > docs/observation.md` from",
        "`bipedrl/encoding.py`; a test fails when this page and the code disagree.",
        "",
        "## The paper's binary state (`env.observation=binary`)",
        "",
        "Bits are written most significant first. The whole vector is stored as `int8`.",
        "",
    ]
    for motors in (4, 6):
        lines += [
            f"### {motors} motors: {size(motors)} inputs",
            "",
            "| # | field | width | offset | meaning |",
            "|---|---|---|---|---|",
        ]
        starts = offsets(motors)
        for i, f in enumerate(layout(motors), 1):
            lines.append(f"| {i} | `{f.name}` | {f.width} | {starts[f.name][0]} | {f.meaning} |")
        lines.append("")
    lines += [
        "## The richer observation (`env.observation=rich`)",
        "",
        "The flags above, as float32, followed by:",
        "",
        "| field | width | unit |",
        "|---|---|---|",
    ]
    lines += [f"| `{n}` | {w} | {u} |" for n, w, u in RICH_EXTRAS]
    lines += [
        "",
        "So 96 + 3·4 + 10 = 118 inputs for 4 motors and 116 + 3·6 + 10 = 144 for 6.",
        "",
    ]
    return "\n".join(lines)


#: Fields appended by the rich observation: (name, width, unit); ``M`` is the motor count.
RICH_EXTRAS = (
    ("joint_pos", "M", "rad"),
    ("joint_vel", "M", "rad/s"),
    ("joint_target", "M", "rad"),
    ("gravity_body", "3", "unit vector in the torso frame"),
    ("angvel_body", "3", "rad/s in the torso frame"),
    ("goal_heading_frame", "2", "goal position in the heading frame, m, clipped to ±2"),
    ("heading_error", "2", "sin, cos of the error to the goal's heading"),
)


if __name__ == "__main__":
    print(layout_markdown(), end="")
