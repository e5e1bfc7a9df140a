"""Frozen configuration of the biped environment: robot, task, observation, reward, physics."""

from __future__ import annotations

import dataclasses
import typing

from bipedrl import _validate
from bipedrl.robots import ROBOTS

#: Task names (the goal sets live in :mod:`bipedrl.tasks`).
TASK_NAMES: tuple[str, ...] = (
    "balance",
    "front",
    "far",
    "side",
    "three",
    "front_back",
    "sideways",
    "turn",
    "custom",
)
OBSERVATIONS: tuple[str, ...] = ("binary", "rich")
REWARDS: tuple[str, ...] = ("paper", "progress")


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the paper's reward terms before the division by ``scale``.

    The shaped sum ``(time + goal + angle + feet) / scale`` lies in ``[-0.6, 1]`` for the
    paper's weights; the environment checks at construction that any weights keep it within
    ``[-1, 1]``.

    Attributes:
        time: weight of the time term (full at step 0, falling to 0 at the episode's end).
        goal: weight of the goal term (the fraction of the start distance covered).
        angle: weight of the angle term (``(180 - |heading error|) / 180``).
        feet: weight of the feet term, ``<= 0``: a penalty while the soles are closer than
            6 cm side to side.
        scale: the shaped sum is divided by this.
    """

    time: float = 25.0
    goal: float = 50.0
    angle: float = 25.0
    feet: float = -10.0
    scale: float = 100.0

    def __post_init__(self) -> None:
        for f in ("time", "goal", "angle"):
            _validate.number(f"env.weights.{f}", getattr(self, f), low=0.0)
        _validate.number("env.weights.feet", self.feet, high=0.0)
        _validate.number("env.weights.scale", self.scale, low=0.0, low_open=True)
        top = (self.time + self.goal + self.angle) / self.scale
        bottom = (-self.goal + self.feet) / self.scale
        if top > 1.0 + 1e-9 or bottom < -1.0 - 1e-9:
            raise ValueError(
                f"env.weights={self} puts the shaped reward in [{bottom:g}, {top:g}]; "
                "time + goal + angle must be <= scale and goal - feet <= scale"
            )


#: Values of ``PhysicsOptions.soles``: the MJCF's sphere soles, or each foot's box.
SOLES: tuple[str, ...] = ("spheres", "box")

#: Values of ``PhysicsOptions.solver``: the MJCF's (Newton for both shipped robots), or MuJoCo's
#: Newton or conjugate-gradient constraint solver.
SOLVERS: tuple[str, ...] = ("mjcf", "newton", "cg")


@dataclasses.dataclass(frozen=True)
class PhysicsOptions:
    """Per-run physics settings that replace the robot's MJCF ``<option>`` values.

    Every number's ``0`` keeps the MJCF's value (both shipped robots: ``timestep="0.02"``,
    i.e. 5 substeps, ``iterations="4"``, ``ls_iterations="6"``); ``soles="spheres"`` and
    ``torso_contacts=True`` keep its contacts and ``solver="mjcf"`` its solver (Newton).
    Applied by :func:`bipedrl.robots.load`; the integrator (implicitfast) stays the MJCF's.
    ``benchmarks/physics_settings.py`` measures their effect on speed and stability.

    Attributes:
        substeps: physics steps per 0.1 s action; the timestep becomes ``0.1 / substeps``
            seconds. 0 keeps the MJCF's timestep.
        iterations: most constraint-solver iterations per physics step. 0 keeps the MJCF's.
        ls_iterations: most line-search iterations per solver iteration. 0 keeps the MJCF's.
        soles: what of each foot touches the floor, one of :data:`SOLES`: ``"spheres"`` (the
            MJCF's four 6 mm spheres at the sole's corners) or ``"box"`` (the foot's box
            instead, whose underside lies at the same height; MJX's box-plane contact differs
            from the C engine's, see ``docs/robots.md``).
        torso_contacts: whether the torso's boxes (``torso``, ``battery``) collide with the
            floor. They only touch it after a fall, which ends the episode (the fall test is
            the torso's height and tilt, not a contact), so ``False`` changes nothing before a
            fall and halves the contacts the solver carries: each box-floor pair is four
            contact rows in MJX whether it touches or not. The fallen robot then sinks through
            the floor until its reset.
        solver: the constraint solver, one of :data:`SOLVERS`: ``"mjcf"`` keeps the MJCF's,
            ``"newton"`` or ``"cg"`` (conjugate gradient: cheaper iterations, more of them to
            converge; ``iterations`` still bounds them).
    """

    substeps: int = 0
    iterations: int = 0
    ls_iterations: int = 0
    soles: str = "spheres"
    torso_contacts: bool = True
    solver: str = "mjcf"

    def __post_init__(self) -> None:
        for f in ("substeps", "iterations", "ls_iterations"):
            _validate.number(f"env.physics.{f}", getattr(self, f), low=0, high=1000, integer=True)
        _validate.choice("env.physics.soles", self.soles, SOLES)
        _validate.choice("env.physics.solver", self.solver, SOLVERS)
        _validate.boolean("env.physics.torso_contacts", self.torso_contacts)


#: ``PhysicsOptions`` field -> its type, which says how :func:`parse_physics` reads its value.
_PHYSICS_TYPES: dict[str, type] = typing.get_type_hints(PhysicsOptions)
_FLAGS = {"1": True, "true": True, "0": False, "false": False}


def parse_physics(text: str) -> PhysicsOptions:
    """``"mjcf"``, ``"substeps=10,iterations=2"`` or ``"soles=box,torso_contacts=0"`` ->
    :class:`PhysicsOptions` (``"mjcf"``: the defaults). The command-line form of
    ``bipedrl bench --physics`` and ``benchmarks/physics_settings.py --variants``.

    Raises:
        ValueError: an unknown field, a number field whose value is not an integer, a flag
            that is not ``0``/``1``/``true``/``false``, or a value out of range or not allowed.
    """
    text = text.strip()
    if text == "mjcf":
        return PhysicsOptions()
    values: dict[str, int | str | bool] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or key not in _PHYSICS_TYPES:
            raise ValueError(
                f"physics {text!r}: {item!r} must be FIELD=VALUE with FIELD one of "
                f"{', '.join(_PHYSICS_TYPES)} (or the whole text 'mjcf')"
            )
        kind = _PHYSICS_TYPES[key]
        if kind is str:
            values[key] = value
        elif kind is bool:
            if value.lower() not in _FLAGS:
                raise ValueError(f"physics {text!r}: {key}={value!r} is not 0, 1, true or false")
            values[key] = _FLAGS[value.lower()]
        else:
            try:
                values[key] = int(value)
            except ValueError:
                raise ValueError(f"physics {text!r}: {key}={value!r} is not an integer") from None
    return PhysicsOptions(**values)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one environment.

    Attributes:
        robot: one of :data:`bipedrl.ROBOTS`.
        task: one of :data:`TASK_NAMES`; ``custom`` takes its goals from ``goals``.
        goals: custom goals as ``(x_m, y_m, heading_deg)`` triples; with a named task they
            replace its goals.
        observation: ``binary`` (the paper's flags) or ``rich`` (flags plus joint positions,
            velocities, targets, gravity direction and angular velocity).
        reward: ``paper`` (the shaped score every step) or ``progress`` (its change since the
            previous step, a potential-based form that leaves the optimal policy unchanged).
        weights: reward-term weights.
        episode_length: actions before a timeout (paper: 500).
        goal_hold_steps: actions to hold stable on the goal to succeed (paper: 20).
        reach_radius: the goal is reached within this distance, metres.
        heading_tolerance_deg: ... and, where the goal has a heading to hold, within this error.
        reset_noise: uniform noise on the standing joint angles at reset, radians.
        push_speed: a push every ``push_interval`` actions sets the torso moving by this
            much more, m/s, in a uniformly random horizontal direction (0: no pushes). The
            held standing pose rides out 0.3 m/s and falls at 0.4 (``docs/robots.md``).
        push_interval: actions between pushes; the first comes after ``push_interval``.
        physics: physics settings (substeps, solver iterations) replacing the MJCF's; the
            defaults keep the MJCF's.
    """

    robot: str = "biped4"
    task: str = "front"
    goals: tuple[tuple[float, float, float], ...] = ()
    observation: str = "binary"
    reward: str = "paper"
    weights: RewardWeights = dataclasses.field(default_factory=RewardWeights)
    episode_length: int = 500
    goal_hold_steps: int = 20
    reach_radius: float = 0.10
    heading_tolerance_deg: float = 15.0
    reset_noise: float = 0.02
    push_speed: float = 0.0
    push_interval: int = 50
    physics: PhysicsOptions = dataclasses.field(default_factory=PhysicsOptions)

    def __post_init__(self) -> None:
        _validate.choice("env.robot", self.robot, ROBOTS)
        _validate.choice("env.task", self.task, TASK_NAMES)
        _validate.choice("env.observation", self.observation, OBSERVATIONS)
        _validate.choice("env.reward", self.reward, REWARDS)
        if not isinstance(self.weights, RewardWeights):
            raise ValueError(f"env.weights={self.weights!r} must be a RewardWeights")
        if not isinstance(self.physics, PhysicsOptions):
            raise ValueError(f"env.physics={self.physics!r} must be a PhysicsOptions")
        _validate.number("env.episode_length", self.episode_length, low=1, high=511, integer=True)
        _validate.number("env.goal_hold_steps", self.goal_hold_steps, low=1, high=31, integer=True)
        _validate.number("env.reach_radius", self.reach_radius, low=0.0, high=1.0, low_open=True)
        _validate.number(
            "env.heading_tolerance_deg",
            self.heading_tolerance_deg,
            low=0.0,
            high=180.0,
            low_open=True,
        )
        _validate.number("env.reset_noise", self.reset_noise, low=0.0, high=0.5)
        _validate.number("env.push_speed", self.push_speed, low=0.0, high=5.0)
        _validate.number("env.push_interval", self.push_interval, low=1, integer=True)
        if self.task == "custom" and not self.goals:
            raise ValueError(
                "env.goals must hold at least one (x, y, heading) goal when env.task='custom'"
            )
        for i, g in enumerate(self.goals):
            if len(g) != 3:
                raise ValueError(f"env.goals[{i}]={g!r} must be (x_m, y_m, heading_deg)")
            for name, v, bound in zip(
                ("x_m", "y_m", "heading_deg"), g, (100.0, 100.0, 360.0), strict=True
            ):
                _validate.number(f"env.goals[{i}].{name}", v, low=-bound, high=bound)
