"""The run configuration: frozen, typed, nested dataclasses, JSON and dotted overrides.

Every dataclass checks its values at construction and names the bad field by its dotted path
(``dqn.gamma``); nothing is mutated afterwards and derived values are methods. A run's config
is saved as JSON beside its checkpoints (:func:`to_json` / :func:`from_json`, strict about
unknown keys) and changed from the command line by :func:`with_overrides`.

Step counts are **transitions** (one environment step of one environment) unless a name says
vector steps (one step of all ``loop.num_envs`` environments together).
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from bipedrl import _validate
from bipedrl.env_config import TASK_NAMES, EnvConfig
from bipedrl.networks import HEADS

#: How :func:`bipedrl.symmetry.symmetric_q` combines a state's values with its mirror
#: image's: not at all (``off``), their ``mean`` or ``max``, or by the goal's side
#: (``right``, ``left``).
Q_RULES = ("off", "mean", "max", "right", "left")
#: What a policy does once it stands on its goal (:func:`bipedrl.policy.stand_q`): ``off``,
#: the network's actions throughout; ``hold``, the action that holds every motor's target
#: whenever the goal counter is running and both soles are on the ground; ``still``, that
#: action whenever the goal counter is running, a sole in the air or not.
STAND_RULES = ("off", "hold", "still")

LOSSES: tuple[str, ...] = ("huber", "mse")
TARGET_UPDATES: tuple[str, ...] = ("hard", "polyak")


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """The learner: network, loss, optimiser, target network and exploration.

    Attributes:
        hidden: widths of the hidden ReLU layers (paper: two of 250).
        head: ``flat`` (one output per joint action) or ``factored`` (three per motor).
        layer_norm: layer normalisation before each hidden ReLU.
        learning_rate: Adam step size.
        adam_eps: Adam's epsilon.
        gamma: discount per action, in ``[0, 1)``.
        batch_size: transitions per gradient update (paper: 32).
        double_q: choose the bootstrap action with the online network (double DQN).
        loss: ``huber`` or ``mse`` (``0.5 * td**2``, Huber's quadratic part).
        huber_delta: where the Huber loss turns linear.
        max_grad_norm: clip gradients to this global norm; 0 turns clipping off.
        n_step: steps per return; each sampled return stops at the end of an episode.
        absorbing_terminal: a terminal step's reward repeats forever after it, so its
            return is ``r / (1 - gamma)``: the goal's +1 is then worth more than any stream
            of shaped rewards below 1, and a fall's -1 costs as much as the best stream gains
            (``docs/reward.md``). Off, a terminal step pays its reward once.
        mirror: replace each sampled transition by its left-right mirror image with
            probability 1/2 (:mod:`bipedrl.symmetry`), so that what the robot learns turning
            or stepping to one side also trains the other; needs a mirror-symmetric robot.
        target_update: ``hard`` (copy every ``target_period`` updates) or ``polyak``
            (``target += tau * (online - target)`` after every update).
        target_period: gradient updates between hard copies.
        tau: Polyak step.
        updates_per_step: gradient updates per vector step (an integer ``>= 1``; to update
            less often than every vector step, use fewer, larger vector steps instead).
        epsilon_start: exploration rate right after the random steps.
        epsilon_end: exploration rate after the decay.
        epsilon_decay_steps: transitions over which epsilon falls linearly; 0 jumps to the end.
        random_steps: transitions of uniformly random actions first (paper: 50,000).
        teacher_margin: weight of DQfD's large-margin loss on a teacher's greedy actions
            (:func:`bipedrl.dqn.margin_loss`), added to the TD loss wherever a stage has a
            teacher; 0 leaves it out. It holds the teacher's choices ahead of the others by
            ``teacher_gap`` unless the TD loss pays for changing them.
        teacher_gap: that margin, in the Q-values' units (the reward's, times ``1 / (1 -
            gamma)`` at most).
    """

    hidden: tuple[int, ...] = (250, 250)
    head: str = "flat"
    layer_norm: bool = False
    learning_rate: float = 1e-4
    adam_eps: float = 1.5e-4  # the larger epsilon Rainbow/Dopamine use with Adam for DQN
    gamma: float = 0.99
    batch_size: int = 32
    double_q: bool = True
    loss: str = "huber"
    huber_delta: float = 1.0
    max_grad_norm: float = 0.0
    n_step: int = 1
    absorbing_terminal: bool = False
    mirror: bool = False
    target_update: str = "hard"
    target_period: int = 1000
    tau: float = 0.005
    updates_per_step: int = 1
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_steps: int = 200_000
    random_steps: int = 50_000
    teacher_margin: float = 0.0
    teacher_gap: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.hidden, tuple):
            raise ValueError(f"dqn.hidden={self.hidden!r} must be a tuple of layer widths")
        for i, width in enumerate(self.hidden):
            _validate.number(f"dqn.hidden[{i}]", width, low=1, integer=True)
        _validate.choice("dqn.head", self.head, HEADS)
        _validate.boolean("dqn.layer_norm", self.layer_norm)
        _validate.number("dqn.learning_rate", self.learning_rate, low=0.0, low_open=True)
        _validate.number("dqn.adam_eps", self.adam_eps, low=0.0, low_open=True)
        _validate.number("dqn.gamma", self.gamma, low=0.0, high=1.0, high_open=True)
        _validate.number("dqn.batch_size", self.batch_size, low=1, integer=True)
        _validate.boolean("dqn.double_q", self.double_q)
        _validate.choice("dqn.loss", self.loss, LOSSES)
        _validate.number("dqn.huber_delta", self.huber_delta, low=0.0, low_open=True)
        _validate.number("dqn.max_grad_norm", self.max_grad_norm, low=0.0)
        _validate.number("dqn.n_step", self.n_step, low=1, integer=True)
        _validate.boolean("dqn.absorbing_terminal", self.absorbing_terminal)
        _validate.boolean("dqn.mirror", self.mirror)
        _validate.choice("dqn.target_update", self.target_update, TARGET_UPDATES)
        _validate.number("dqn.target_period", self.target_period, low=1, integer=True)
        _validate.number("dqn.tau", self.tau, low=0.0, high=1.0, low_open=True)
        _validate.number("dqn.updates_per_step", self.updates_per_step, low=1, integer=True)
        _validate.number("dqn.epsilon_start", self.epsilon_start, low=0.0, high=1.0)
        _validate.number("dqn.epsilon_end", self.epsilon_end, low=0.0, high=1.0)
        _validate.number("dqn.epsilon_decay_steps", self.epsilon_decay_steps, low=0, integer=True)
        _validate.number("dqn.random_steps", self.random_steps, low=0, integer=True)
        _validate.number("dqn.teacher_margin", self.teacher_margin, low=0.0)
        _validate.number("dqn.teacher_gap", self.teacher_gap, low=0.0, low_open=True)


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    """The replay buffer.

    Attributes:
        capacity: transitions held (paper: 1,000,000); the buffer keeps
            ``capacity // num_envs`` vector steps of every environment.
        compact_obs: store ``env.observation=rich`` observations as int8 flags plus float16
            physics quantities (:func:`bipedrl.replay.pack_obs`) instead of float32: 154
            instead of 486 bytes per biped4 transition, 186 instead of 590 for biped6.
            The learner sees the rounded values (relative error at most 2**-11); acting and
            evaluation see the exact ones. No effect on the binary state, already int8.
    """

    capacity: int = 1_000_000
    compact_obs: bool = False

    def __post_init__(self) -> None:
        _validate.number("replay.capacity", self.capacity, low=1, integer=True)
        _validate.boolean("replay.compact_obs", self.compact_obs)

    def rows(self, num_envs: int) -> int:
        """Vector steps held per environment: ``capacity // num_envs``."""
        return self.capacity // num_envs


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """The training loop.

    Attributes:
        num_envs: environments stepped together.
        total_steps: transitions to train for when ``stages`` is empty.
        chunk_steps: vector steps per jitted chunk; the host evaluates, logs and checkpoints
            between chunks, so this is the granularity of everything the host does.
        eval_every: transitions between evaluations (paper: 20,000); an evaluation runs at
            the first chunk boundary at or past each multiple.
        eval_episodes: greedy evaluation episodes per goal (paper: 10).
        seed: the run's PRNG seed.
        bootstrap_on_timeout: treat the episode-length timeout as a truncation and bootstrap
            through it. Off by default: the step counter is part of the observation, so the
            paper's timeout is a true terminal state of the MDP.
        eval_mirror: the rule of :data:`Q_RULES` by which the evaluations' greedy policy also
            consults each state's mirror image, and so by which the best parameters are
            chosen; a policy loaded from the run acts by it too (unless its ``policy.json``
            names another). Other than ``off`` it needs a biped environment.
        eval_confirm: an evaluation that beats the best is run again on fresh episodes (its
            own PRNG key), and its parameters become the best only if the mean of the two
            scores beats the best's, which is then that mean: the choice among many noisy
            evaluations is made on half their variance, and picks less luck.
        act_mirror: the robots also act by ``eval_mirror``'s rule while they collect
            transitions (the learner, and a teacher before its handover; epsilon-greedy as
            ever), so that the buffer holds the policy the run is judged by, not the network
            alone. Needs an ``eval_mirror`` other than ``off``.
        eval_stand: the rule of :data:`STAND_RULES` by which the evaluations' greedy policy
            acts once it stands on its goal, after ``eval_mirror``'s, and so by which the best
            parameters are chosen; a policy loaded from the run acts by it too (unless its
            ``policy.json`` names another). The robots collect transitions without it. Other
            than ``off`` it needs a biped environment.
    """

    num_envs: int = 1
    total_steps: int = 1_000_000
    chunk_steps: int = 1000
    eval_every: int = 20_000
    eval_episodes: int = 10
    seed: int = 0
    bootstrap_on_timeout: bool = False
    eval_mirror: str = "off"
    eval_confirm: bool = False
    act_mirror: bool = False
    eval_stand: str = "off"

    def __post_init__(self) -> None:
        _validate.number("loop.num_envs", self.num_envs, low=1, integer=True)
        _validate.number("loop.total_steps", self.total_steps, low=1, integer=True)
        _validate.number("loop.chunk_steps", self.chunk_steps, low=1, integer=True)
        _validate.number("loop.eval_every", self.eval_every, low=1, integer=True)
        _validate.number("loop.eval_episodes", self.eval_episodes, low=1, integer=True)
        _validate.number("loop.seed", self.seed, low=0, high=2**32 - 1, integer=True)
        _validate.boolean("loop.bootstrap_on_timeout", self.bootstrap_on_timeout)
        _validate.choice("loop.eval_mirror", self.eval_mirror, Q_RULES)
        _validate.boolean("loop.eval_confirm", self.eval_confirm)
        _validate.boolean("loop.act_mirror", self.act_mirror)
        _validate.choice("loop.eval_stand", self.eval_stand, STAND_RULES)
        if self.act_mirror and self.eval_mirror == "off":
            raise ValueError(
                "loop.act_mirror=true acts by loop.eval_mirror's rule, which is 'off'; set "
                f"loop.eval_mirror to one of {', '.join(repr(r) for r in Q_RULES if r != 'off')}"
            )

    def chunk_transitions(self) -> int:
        """Transitions per jitted chunk: ``num_envs * chunk_steps``."""
        return self.num_envs * self.chunk_steps


@dataclasses.dataclass(frozen=True)
class StageConfig:
    """One generation of the paper's curriculum.

    The first stage learns from scratch with epsilon-greedy exploration, or from
    ``TrainConfig.teacher`` where one is named. Every later stage has a teacher, the best
    greedy policy of the stage before it, which acts (plus ``teacher_epsilon`` random
    actions) while a new network learns off-policy.

    Attributes:
        task: the stage's task, one of :data:`bipedrl.env_config.TASK_NAMES`; it replaces
            ``env.task`` for the stage.
        total_steps: transitions the stage trains for.
        teacher_epsilon: probability of a uniformly random action instead of the teacher's.
        init_from_teacher: start the new network from the teacher's parameters instead of a
            fresh initialisation (on the first stage only with ``TrainConfig.teacher``).
        handover_steps: 0: the teacher acts for the whole stage; otherwise the learner's own
            epsilon-greedy policy acts after this many transitions of the stage, at
            ``dqn.epsilon_end`` (a stage with a teacher does not follow the epsilon schedule).
    """

    task: str
    total_steps: int
    teacher_epsilon: float = 0.01
    init_from_teacher: bool = False
    handover_steps: int = 0

    def __post_init__(self) -> None:
        _validate.choice("stage.task", self.task, TASK_NAMES)
        _validate.number("stage.total_steps", self.total_steps, low=1, integer=True)
        _validate.number("stage.teacher_epsilon", self.teacher_epsilon, low=0.0, high=1.0)
        _validate.boolean("stage.init_from_teacher", self.init_from_teacher)
        _validate.number(
            "stage.handover_steps", self.handover_steps, low=0, high=self.total_steps, integer=True
        )


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A whole run.

    Attributes:
        env: the environment; with ``stages`` each stage replaces its ``task``.
        dqn: the learner.
        replay: the replay buffer.
        loop: the training loop.
        stages: the curriculum; empty means one stage learning ``env.task`` from scratch for
            ``loop.total_steps`` (see :meth:`stage_plan`).
        teacher: a shipped policy's name (``"biped4/front"``) or a run directory whose best
            greedy policy teaches the first stage as the stage before it would teach a later
            one: a generation that starts from a saved one. It must have this run's robot,
            observation and network (``dqn.hidden``, ``dqn.head``, ``dqn.layer_norm``); it is
            loaded when the first stage starts; of an ensemble policy, the folder's own network
            teaches (:func:`bipedrl.policy.load_policy` with ``ensemble=False``) unless
            ``teacher_ensemble``. ``""``: the first stage has no teacher.
        teacher_ensemble: of an ensemble ``teacher``, all its networks teach: the mean of their
            action values (:func:`bipedrl.policy.ensemble_q`) acts before the handover and
            gives the margin loss its actions (``dqn.teacher_margin``), so that one network
            learns the policy the ensemble ships as; ``init_from_teacher`` still starts from
            the folder's own network. A one-network teacher teaches as without it.
    """

    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    dqn: DQNConfig = dataclasses.field(default_factory=DQNConfig)
    replay: ReplayConfig = dataclasses.field(default_factory=ReplayConfig)
    loop: LoopConfig = dataclasses.field(default_factory=LoopConfig)
    stages: tuple[StageConfig, ...] = ()
    teacher: str = ""
    teacher_ensemble: bool = False

    def __post_init__(self) -> None:
        for name, kind in (
            ("env", EnvConfig),
            ("dqn", DQNConfig),
            ("replay", ReplayConfig),
            ("loop", LoopConfig),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}={getattr(self, name)!r} must be a {kind.__name__}")
        if not isinstance(self.stages, tuple) or not all(
            isinstance(s, StageConfig) for s in self.stages
        ):
            raise ValueError(f"stages={self.stages!r} must be a tuple of StageConfig")
        num_envs, n_step = self.loop.num_envs, self.dqn.n_step
        if self.replay.capacity < num_envs * n_step:
            raise ValueError(
                f"replay.capacity={self.replay.capacity} must be >= loop.num_envs * dqn.n_step "
                f"= {num_envs * n_step} (one n-step window per environment)"
            )
        if self.dqn.batch_size > self.replay.capacity:
            raise ValueError(
                f"dqn.batch_size={self.dqn.batch_size} must be <= "
                f"replay.capacity={self.replay.capacity}"
            )
        chunk = self.loop.chunk_transitions()
        if self.loop.eval_every < chunk:
            raise ValueError(
                f"loop.eval_every={self.loop.eval_every} must be >= loop.num_envs * "
                f"loop.chunk_steps = {chunk}: evaluations happen between chunks"
            )
        for i, stage in enumerate(self.stage_plan()):
            where = f"stages[{i}].total_steps" if self.stages else "loop.total_steps"
            if stage.total_steps < chunk:
                raise ValueError(
                    f"{where}={stage.total_steps} must be >= loop.num_envs * loop.chunk_steps "
                    f"= {chunk} (one chunk)"
                )
        if not isinstance(self.teacher, str):
            raise ValueError(f"teacher={self.teacher!r} must be a policy name or a run directory")
        _validate.boolean("teacher_ensemble", self.teacher_ensemble)
        if self.teacher_ensemble and not self.teacher:
            raise ValueError("teacher_ensemble=True needs teacher=POLICY: an ensemble to teach")
        if self.stages and self.stages[0].init_from_teacher and not self.teacher:
            raise ValueError(
                "stages[0].init_from_teacher=True needs teacher=POLICY: the first stage has no "
                "stage before it to learn from"
            )
        if self.dqn.teacher_margin > 0 and not self.teacher and len(self.stages) < 2:
            raise ValueError(
                f"dqn.teacher_margin={self.dqn.teacher_margin!r} needs a teacher: name one with "
                "teacher=POLICY, or give stages after the first (each learns from the one "
                "before it)"
            )

    def stage_plan(self) -> tuple[StageConfig, ...]:
        """The stages to run: ``stages``, or the single from-scratch stage it defaults to."""
        if self.stages:
            return self.stages
        return (StageConfig(task=self.env.task, total_steps=self.loop.total_steps),)


def paper_curriculum(
    front_steps: int = 1_000_000,
    three_steps: int = 3_500_000,
    teacher_epsilon: float = 0.01,
) -> tuple[StageConfig, ...]:
    """The paper's generations: 0.25 m ahead from scratch, then three goals from its teacher.

    Args:
        front_steps: transitions of the first generation (task ``front``).
        three_steps: transitions of the second (task ``three``: 1 m ahead and two goals 1.4 m
            away at 45 degrees; the paper reports 7,000 episodes, at most 3.5 M transitions).
        teacher_epsilon: random-action rate added to the teacher (paper: 1 %).

    Returns:
        The two stages.
    """
    return (
        StageConfig(task="front", total_steps=front_steps),
        StageConfig(task="three", total_steps=three_steps, teacher_epsilon=teacher_epsilon),
    )


def single_task(cfg: TrainConfig, task: str) -> TrainConfig:
    """``cfg`` reduced to training ``task`` from scratch: no curriculum, one stage.

    The single stage's budget (``loop.total_steps``) is the curriculum's first stage's, so a
    preset sized for its curriculum stays valid (``bipedrl train --task``).
    """
    _validate.choice("task", task, TASK_NAMES)
    loop = cfg.loop
    if cfg.stages:
        loop = dataclasses.replace(loop, total_steps=cfg.stages[0].total_steps)
    return dataclasses.replace(
        cfg, env=dataclasses.replace(cfg.env, task=task), loop=loop, stages=()
    )


def _paper() -> TrainConfig:
    return TrainConfig(
        dqn=DQNConfig(),
        replay=ReplayConfig(capacity=1_000_000),
        loop=LoopConfig(num_envs=1, chunk_steps=1000, eval_every=20_000, eval_episodes=10),
        stages=paper_curriculum(),
    )


def _gpu() -> TrainConfig:
    # From the H100 runs of 2026-12-15 (docs/training.md): a vector step costs about the same
    # time from 10 to 16,384 robots, so 16,384 robots doubled the env throughput of 4,096, and
    # an evaluation of 100 episodes costs what 10 did. Batch, learning rate, n-step, target
    # period, clipping and ε decay are the values of the runs that learned `front`, with the
    # batch doubled to keep one sampled transition per collected one.
    return TrainConfig(
        dqn=DQNConfig(
            learning_rate=3e-4,
            batch_size=8192,
            updates_per_step=2,
            target_update="hard",
            target_period=500,
            n_step=3,
            max_grad_norm=10.0,
            epsilon_decay_steps=10_000_000,
            random_steps=50_000,
        ),
        replay=ReplayConfig(capacity=16_777_216),  # 1024 vector steps of 16,384 robots, 3.4 GB
        loop=LoopConfig(
            num_envs=16_384,
            chunk_steps=256,  # 4,194,304 transitions per chunk
            eval_every=8_388_608,  # every second chunk
            eval_episodes=100,
        ),
        stages=paper_curriculum(front_steps=200_000_000, three_steps=400_000_000),
    )


def _quick() -> TrainConfig:
    return TrainConfig(
        dqn=DQNConfig(
            hidden=(64, 64),
            learning_rate=1e-3,
            batch_size=64,
            target_period=200,
            epsilon_decay_steps=15_000,
            random_steps=5_000,
        ),
        replay=ReplayConfig(capacity=32_000),
        loop=LoopConfig(
            num_envs=16,
            total_steps=30_000,
            chunk_steps=125,  # 2,000 transitions per chunk
            eval_every=10_000,
            eval_episodes=2,
        ),
    )


#: Preset name -> a function building that preset afresh.
PRESETS: Mapping[str, Callable[[], TrainConfig]] = types.MappingProxyType(
    {"paper": _paper, "gpu": _gpu, "quick": _quick}
)


def preset(name: str) -> TrainConfig:
    """The named preset (``paper``, ``gpu`` or ``quick``), built fresh."""
    _validate.choice("preset", name, PRESETS)
    return PRESETS[name]()


def to_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The config as nested dicts of JSON values (tuples stay tuples)."""
    return dataclasses.asdict(cfg)


def to_json(cfg: TrainConfig) -> str:
    """The config as indented JSON."""
    return json.dumps(to_dict(cfg), indent=2)


def from_dict(data: Mapping[str, Any]) -> TrainConfig:
    """Rebuild a config from :func:`to_dict`'s form; lists become tuples.

    Missing keys take their defaults; an unknown key, or a value of the wrong type, raises
    ``ValueError`` naming it.
    """
    return _build(TrainConfig, data, "")


def from_json(text: str) -> TrainConfig:
    """Rebuild a config from :func:`to_json`'s text."""
    return from_dict(json.loads(text))


def with_overrides(cfg: TrainConfig, overrides: Sequence[str]) -> TrainConfig:
    """A copy of ``cfg`` with dotted ``key=value`` overrides applied, validated once at the end.

    Values are parsed by the field's annotated type: ``int`` (``1000``, ``1_000``, ``1e6``),
    ``float``, ``bool`` (``true``/``false``, ``1``/``0``, ``yes``/``no``), ``str``, a tuple
    as comma-separated items (``dqn.hidden=256,256``; empty for ``()``), a tuple of tuples as
    ``;``-separated groups (``env.goals=1,0,0;0,1,90``), or any tuple as JSON
    (``stages=[{"task": "front", "total_steps": 100000}]``).

    Args:
        cfg: the config to start from.
        overrides: strings such as ``"dqn.learning_rate=3e-4"`` or ``"env.task=three"``.

    Returns:
        The new config.
    """
    data = to_dict(cfg)
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep:
            raise ValueError(f"override {item!r} must look like key=value")
        cls: type = TrainConfig
        node = data
        parts = key.split(".")
        for depth, name in enumerate(parts):
            hints = _fields(cls)
            prefix = ".".join(parts[:depth])
            if name not in hints:
                raise ValueError(
                    f"unknown key {key!r}: {name!r} is not one of "
                    f"{', '.join(_dotted(prefix, h) for h in hints)}"
                )
            tp = hints[name]
            if depth < len(parts) - 1:
                if not dataclasses.is_dataclass(tp):
                    raise ValueError(
                        f"unknown key {key!r}: {_dotted(prefix, name)} is a {_type_name(tp)} "
                        "with no fields; set it whole (tuples also as JSON)"
                    )
                cls, node = tp, node[name]
            elif dataclasses.is_dataclass(tp):
                raise ValueError(
                    f"{key} is a group; set one of its fields: "
                    f"{', '.join(_dotted(key, h) for h in _fields(tp))}"
                )
            else:
                node[name] = _parse(tp, text.strip(), key)
    return from_dict(data)


def _dotted(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _fields(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _type_name(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp)


def _build(cls: type, data: object, path: str) -> Any:
    if not isinstance(data, Mapping):
        raise ValueError(f"{path or 'config'}={data!r} must be a mapping of {cls.__name__} fields")
    hints = _fields(cls)
    unknown = [k for k in data if k not in hints]
    if unknown:
        raise ValueError(
            f"unknown key {_dotted(path, unknown[0])!r}; allowed keys: "
            f"{', '.join(_dotted(path, h) for h in hints)}"
        )
    values = {k: _convert(hints[k], v, _dotted(path, k)) for k, v in data.items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        # An element of a tuple (a stage) names its fields without its index: add it.
        if path.endswith("]") or isinstance(err, TypeError):
            raise ValueError(f"{path or 'config'}: {err}") from err
        raise


def _convert(tp: Any, value: object, path: str) -> Any:
    """A JSON value -> the annotated type, refusing values of the wrong kind."""
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    origin = typing.get_origin(tp)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{path}={value!r} must be a list ({_type_name(tp)})")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{path}={value!r} must have {len(args)} items ({_type_name(tp)})")
        return tuple(
            _convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{path}={value!r} must be a bool")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path}={value!r} must be an int")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{path}={value!r} must be a float")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{path}={value!r} must be a str")
        return value
    raise TypeError(f"{path}: no conversion for type {_type_name(tp)}")


def _parse(tp: Any, text: str, key: str) -> Any:
    """A command-line string -> a JSON-style value of the annotated type (checked later)."""
    origin = typing.get_origin(tp)
    try:
        if origin is tuple:
            if text.startswith("["):
                return json.loads(text)
            if not text:
                return []
            args = typing.get_args(tp)
            inner = args[0]
            if typing.get_origin(inner) is tuple:
                return [_parse(inner, group.strip(), key) for group in text.split(";")]
            if len(args) == 2 and args[1] is Ellipsis:
                return [_parse(inner, item.strip(), key) for item in text.split(",")]
            return [
                _parse(a, item.strip(), key) for a, item in zip(args, text.split(","), strict=True)
            ]
        if tp is bool:
            lowered = text.lower()
            if lowered in ("true", "1", "yes", "on"):
                return True
            if lowered in ("false", "0", "no", "off"):
                return False
            raise ValueError(text)
        if tp is int:
            try:
                return int(text)
            except ValueError:
                number = float(text)
                if not number.is_integer():
                    raise
                return int(number)
        if tp is float:
            number = float(text)
            if not math.isfinite(number):
                raise ValueError(text)
            return number
        if tp is str:
            return text
    except ValueError as err:
        raise ValueError(f"{key}={text!r} cannot be read as {_type_name(tp)}") from err
    raise TypeError(f"{key}: no parser for type {_type_name(tp)}")
