"""Stand-alone policies: the best parameters of a run (or a shipped policy) as ``obs -> action``."""

from __future__ import annotations

import dataclasses
import json
import operator
import pathlib
import shutil
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from bipedrl import _validate, actions, checkpoint, dqn, encoding, evaluate, symmetry
from bipedrl.config import Q_RULES, STAND_RULES, TrainConfig

#: Shipped policies live in ``bipedrl/policies/<robot>/<task>/`` (each a run directory).
POLICIES_DIR = pathlib.Path(__file__).parent / "policies"

#: Optional file of a run directory or policy folder: ``{"mirror": RULE}``, the rule of
#: :data:`bipedrl.config.Q_RULES` the policy acts by when loaded (absent: the run's
#: ``loop.eval_mirror``, the rule its best parameters were chosen by), and optionally
#: ``"ensemble": [DIR, ...]``: further policy folders (paths relative to this one) whose
#: networks' action values are averaged with the folder's own (:func:`ensemble_q`), and
#: ``"stand": RULE``, a rule of :data:`STAND_RULES` (absent: the run's ``loop.eval_stand``).
POLICY_FILE = "policy.json"


def stand_q(q_values: evaluate.QFunction, motors: int, rule: str) -> evaluate.QFunction:
    """``q_values`` under a rule of :data:`STAND_RULES` for the actions taken on the goal.

    Under ``hold``, a state whose ``goal_counter_state`` is not zero (the robot has stood
    stable on its goal for at least one action) and whose ``feet_z_flag`` bits are both zero
    (neither sole lifted) keeps the value of the hold action (:func:`bipedrl.actions.hold`)
    and gives every other action ``-inf``, so the greedy policy stops where it stands
    instead of walking on while the counter runs; with a sole in the air the network acts,
    to put it down. Under ``still`` the hold action is taken in every state whose counter
    runs, a sole in the air or not: the pose that stood stable on the goal is kept as it
    is. Both read the paper's flags, which begin the binary and the rich observation alike.

    Args:
        q_values: ``(params, obs (B, D)) -> (B, 3**motors)``.
        motors: the robot's motors (at least 1 for ``hold`` and ``still``).
        rule: one of :data:`STAND_RULES`.

    Returns:
        ``(params, obs (B, D)) -> (B, 3**motors)``; ``q_values`` itself for ``off``.

    Raises:
        ValueError: an unknown rule, or a rule other than ``off`` for an environment without
            motors.
    """
    _validate.choice("stand rule", rule, STAND_RULES)
    if rule == "off":
        return q_values
    if motors < 1:
        raise ValueError(f"stand rule {rule!r} needs a robot's flags; this policy has no motors")
    fields = encoding.offsets(motors)
    (c0, c1), (f0, f1) = fields["goal_counter_state"], fields["feet_z_flag"]
    hold = actions.hold(motors)

    def q(params: Any, obs: jax.Array) -> jax.Array:
        values = q_values(params, obs)
        standing = jnp.any(obs[:, c0:c1] > 0, axis=-1)
        if rule == "hold":
            standing &= jnp.all(obs[:, f0:f1] == 0, axis=-1)
        barred = standing[:, None] & (jnp.arange(values.shape[-1]) != hold)
        return jnp.where(barred, -jnp.inf, values)

    return q


def ensemble_q(q_values: evaluate.QFunction) -> evaluate.QFunction:
    """The mean of ``q_values`` over networks whose parameters are stacked on a leading axis.

    Args:
        q_values: one network's ``(params, obs (B, D)) -> (B, A)``.

    Returns:
        ``(params, obs (B, D)) -> (B, A)`` for ``params`` whose every leaf has a leading axis
        of ``M`` networks: the mean of their ``M`` values of each joint action (averaged
        DQN at action time, which steadies a greedy policy whose networks err differently).
    """

    def q(params: Any, obs: jax.Array) -> jax.Array:
        return jnp.mean(jax.vmap(q_values, in_axes=(0, None))(params, obs), axis=0)

    return q


@dataclasses.dataclass(frozen=True, eq=False)
class Policy:
    """A greedy policy; call it with observations ``(D,)`` or ``(B, D)`` for actions ``()`` or
    ``(B,)`` (int32). It works inside ``jax.jit`` and ``jax.vmap``.

    Attributes:
        params: the online network's parameters; for an ensemble of ``networks`` networks,
            every leaf stacked on a leading axis of that size (member 0 the folder's own).
        config: the run's configuration.
        stage: the stage whose best parameters these are.
        task: that stage's task.
        num_actions: joint actions.
        motors: the robot's motors (0 for environments without).
        observation_size: inputs the network takes.
        meta: the evaluation metrics saved with the parameters.
        mirror: how the policy also consults the left-right mirror image of each state
            (:data:`bipedrl.config.Q_RULES`; :func:`bipedrl.symmetry.symmetric_q`): ``off``
            (the network alone), ``mean`` or ``max`` of the two views, or ``right`` / ``left``
            (the view that puts the goal on that side).
        networks: networks whose action values are averaged (:func:`ensemble_q`); 1 for
            one network. The mirror rule applies to the average.
        stand: what it does once it stands on its goal (:data:`STAND_RULES`,
            :func:`stand_q`), after the mirror rule.
    """

    params: Any
    config: TrainConfig
    stage: int
    task: str
    num_actions: int
    motors: int
    observation_size: int
    meta: dict[str, Any]
    mirror: str = "off"
    networks: int = 1
    stand: str = "off"

    def __post_init__(self) -> None:
        _validate.choice("mirror", self.mirror, Q_RULES)
        _validate.number("networks", self.networks, low=1, integer=True)
        _validate.choice("stand", self.stand, STAND_RULES)
        if self.stand != "off" and self.motors < 1:
            raise ValueError(
                f"stand={self.stand!r} needs a robot's flags; this policy has no motors"
            )

    @property
    def robot(self) -> str:
        """The robot of the run's environment config."""
        return self.config.env.robot

    def check_env(self, env: Any) -> None:
        """Refuse an environment this policy was not trained for.

        Args:
            env: a Brax-style environment (a :class:`~bipedrl.env.BipedEnv` names its robot).

        Raises:
            ValueError: different actions, motors or observation size, naming both sides.
        """
        cfg = getattr(env, "cfg", None)
        robot = getattr(cfg, "robot", type(env).__name__)
        mine = (self.num_actions, self.motors, self.observation_size)
        theirs = (int(env.num_actions), int(getattr(env, "motors", 0)), int(env.observation_size))
        if mine != theirs:
            raise ValueError(
                f"the policy was trained on {self.robot} ({mine[0]} actions, {mine[1]} motors, "
                f"{mine[2]} inputs); the environment is {robot} ({theirs[0]} actions, "
                f"{theirs[1]} motors, {theirs[2]} inputs)"
            )

    def q_function(self) -> evaluate.QFunction:
        """``(params, obs (B, D)) -> (B, num_actions)`` joint-action values, mirror and stand
        rules included."""
        learner = dqn.make_learner(self.config.dqn, self.num_actions, self.motors)
        q = learner.q_values if self.networks == 1 else ensemble_q(learner.q_values)
        if self.mirror != "off":
            q = symmetry.symmetric_q(q, symmetry.robot_mirror(self.robot), self.mirror)
        return stand_q(q, self.motors, self.stand)

    def __call__(self, obs: jax.Array) -> jax.Array:
        obs = jnp.asarray(obs)
        batch = obs[None] if obs.ndim == 1 else obs
        if self.mirror == "off" and self.networks == 1 and self.stand == "off":
            learner = dqn.make_learner(self.config.dqn, self.num_actions, self.motors)
            actions = learner.greedy(self.params, batch)
        else:
            actions = jnp.argmax(self.q_function()(self.params, batch), axis=-1).astype(jnp.int32)
        return actions[0] if obs.ndim == 1 else actions


def resolve(name_or_dir: str | pathlib.Path) -> pathlib.Path:
    """A run directory, or the folder of a shipped policy named ``robot/task``."""
    path = pathlib.Path(name_or_dir)
    if (path / "config.json").is_file():
        return path
    shipped = POLICIES_DIR / str(name_or_dir)
    if (shipped / "config.json").is_file():
        return shipped
    names = sorted(
        f"{p.parent.parent.name}/{p.parent.name}" for p in POLICIES_DIR.glob("*/*/config.json")
    )
    raise checkpoint.CheckpointError(
        f"{name_or_dir}: neither a run directory (no config.json) nor a shipped policy"
        + (f" (shipped: {', '.join(names)})" if names else "")
    )


def write_env_spec(run_dir: pathlib.Path, env: Any) -> None:
    """Record the action and observation sizes the run's networks were built for."""
    spec = {
        "num_actions": int(env.num_actions),
        "motors": int(getattr(env, "motors", 0)),
        "observation_size": int(env.observation_size),
    }
    (pathlib.Path(run_dir) / "env.json").write_text(json.dumps(spec))


class PolicyFile(NamedTuple):
    """What a :data:`POLICY_FILE` says: the mirror rule, the ensemble's other members (their
    folders; empty for one network) and the stand rule."""

    mirror: str
    members: tuple[pathlib.Path, ...]
    stand: str


def _read_policy_file(run_dir: pathlib.Path, default: str, stand: str) -> PolicyFile:
    """The rules and ensemble members of ``run_dir``'s :data:`POLICY_FILE`.

    Args:
        run_dir: a run directory or policy folder.
        default: the mirror rule where there is no file.
        stand: the stand rule where the file names none (or there is no file).

    Returns:
        The members are ``run_dir`` joined with each path of ``"ensemble"``.

    Raises:
        CheckpointError: the file is not JSON of the form ``{"mirror": RULE}`` with optionally
            ``"ensemble": [DIR, ...]`` (a non-empty list of relative paths) and
            ``"stand": RULE``, naming the allowed rules.
    """
    path = run_dir / POLICY_FILE
    if not path.is_file():
        return PolicyFile(default, (), stand)
    try:
        spec = json.loads(path.read_text())
    except ValueError as e:
        raise checkpoint.CheckpointError(f"{path}: not JSON ({e})") from e
    if (
        not isinstance(spec, dict)
        or not {"mirror"} <= set(spec) <= {"mirror", "ensemble", "stand"}
        or spec["mirror"] not in Q_RULES
        or spec.get("stand", stand) not in STAND_RULES
    ):
        raise checkpoint.CheckpointError(
            f'{path}: must be {{"mirror": RULE}} with RULE one of {", ".join(Q_RULES)}, and '
            f'optionally "ensemble": [DIR, ...] and "stand": one of {", ".join(STAND_RULES)}; '
            f"got {spec!r}"
        )
    members = spec.get("ensemble", [])
    if "ensemble" in spec and not (
        isinstance(members, list)
        and members
        and all(isinstance(m, str) and m and not pathlib.Path(m).is_absolute() for m in members)
    ):
        raise checkpoint.CheckpointError(
            f'{path}: "ensemble" must be a non-empty list of folders relative to {run_dir}; '
            f"got {members!r}"
        )
    return PolicyFile(spec["mirror"], tuple(run_dir / m for m in members), spec.get("stand", stand))


#: The config fields two runs' networks share where one stands in for the other: a teacher's
#: parameters start a learner, and an ensemble's are stacked into one batch.
NETWORK_FIELDS = ("env.robot", "env.observation", "dqn.hidden", "dqn.head", "dqn.layer_norm")


def network_differences(theirs: TrainConfig, ours: TrainConfig, label: str) -> list[str]:
    """``"FIELD THEIRS (LABEL: OURS)"`` for each of :data:`NETWORK_FIELDS` that differs."""
    differ = []
    for name in NETWORK_FIELDS:
        t, o = operator.attrgetter(name)(theirs), operator.attrgetter(name)(ours)
        if t != o:
            differ.append(f"{name} {t!r} ({label}: {o!r})")
    return differ


def _with_members(policy: Policy, members: tuple[pathlib.Path, ...], where: pathlib.Path) -> Policy:
    """``policy`` with the networks of ``members`` stacked after its own.

    Raises:
        CheckpointError: a member that does not load, is itself an ensemble, or has another
            robot, observation, network, task or action and observation sizes than ``policy``.
    """
    mine = (policy.num_actions, policy.motors, policy.observation_size)
    stacked = [policy.params]
    for folder in members:
        try:
            other = load_policy(folder)
        except checkpoint.CheckpointError as e:
            raise checkpoint.CheckpointError(f"{where / POLICY_FILE}: member {folder}: {e}") from e
        if other.networks > 1:
            raise checkpoint.CheckpointError(
                f"{where / POLICY_FILE}: member {folder} is itself an ensemble; name its members"
            )
        differ = network_differences(other.config, policy.config, "this policy")
        if other.task != policy.task:
            differ.append(f"task {other.task!r} (this policy: {policy.task!r})")
        if (other.num_actions, other.motors, other.observation_size) != mine:
            differ.append("num_actions, motors, observation_size")
        if differ:
            raise checkpoint.CheckpointError(
                f"{where / POLICY_FILE}: member {folder} differs: " + ", ".join(differ)
            )
        stacked.append(other.params)
    params = jax.tree.map(lambda *xs: jnp.stack(xs), *stacked)
    return dataclasses.replace(policy, params=params, networks=len(stacked))


def load_policy(
    name_or_dir: str | pathlib.Path,
    stage: int | None = None,
    env: Any = None,
    ensemble: bool = True,
) -> Policy:
    """The best evaluated parameters of a run as a stand-alone :class:`Policy`, acting by the
    mirror rule of its :data:`POLICY_FILE`, else the one its evaluations chose it by
    (``loop.eval_mirror``), and by the file's stand rule, else the run's
    (``loop.eval_stand``); with the file's ``"ensemble"``, the members' networks too.

    Args:
        name_or_dir: a run directory, or a shipped policy's name such as ``"biped4/front"``.
        stage: which stage's best (default: the last stage that has one).
        env: if given, the environment the policy will act in (see :meth:`Policy.check_env`).
        ensemble: load the members a :data:`POLICY_FILE` names with the folder's own network;
            ``False``: that network alone.

    Raises:
        CheckpointError: missing, damaged or foreign run or checkpoint, or an ensemble member
            that is so or does not match the folder's network.
        ValueError: ``env`` does not match the policy.
    """
    run_dir = resolve(name_or_dir)
    cfg = checkpoint.read_config(run_dir)
    spec_path = run_dir / "env.json"
    if not spec_path.is_file():
        raise checkpoint.CheckpointError(f"{run_dir}: no env.json (training never started?)")
    try:
        spec = json.loads(spec_path.read_text())
        spec = {k: int(spec[k]) for k in ("num_actions", "motors", "observation_size")}
    except (ValueError, KeyError, TypeError) as e:
        raise checkpoint.CheckpointError(f"{spec_path}: not a valid env spec ({e!r})") from e
    mirror, members, stand = _read_policy_file(run_dir, cfg.loop.eval_mirror, cfg.loop.eval_stand)
    plan = cfg.stage_plan()
    indices = [stage] if stage is not None else list(range(len(plan)))[::-1]
    learner = dqn.make_learner(cfg.dqn, spec["num_actions"], spec["motors"])
    like = jax.eval_shape(
        lambda: learner.init(jax.random.PRNGKey(0), jnp.zeros((1, spec["observation_size"])))
    ).params.online
    for i in indices:
        if not 0 <= i < len(plan):
            raise checkpoint.CheckpointError(f"stage={i} is out of range; the run has {len(plan)}")
        path = checkpoint.stage_dir(run_dir, i, plan[i].task)
        if not (path / "best").is_dir():
            continue
        ckpt = checkpoint.StageCheckpoints(path, read_only=True)
        try:
            if ckpt.best_meta() is None:
                continue
            params, meta = ckpt.restore_best(like)
        finally:
            ckpt.close()
        policy = Policy(
            params=params,
            config=cfg,
            stage=i,
            task=plan[i].task,
            num_actions=spec["num_actions"],
            motors=spec["motors"],
            observation_size=spec["observation_size"],
            meta=meta,
            mirror=mirror,
            stand=stand,
        )
        if members and ensemble:
            policy = _with_members(policy, members, run_dir)
        if env is not None:
            policy.check_env(env)
        return policy
    raise checkpoint.CheckpointError(f"{run_dir}: no best checkpoint in any stage yet")


def export_policy(
    run_dir: pathlib.Path | str,
    dest: pathlib.Path | str,
    figures: dict[str, Any] | None = None,
    stage: int | None = None,
    mirror: str | None = None,
    members: Sequence[pathlib.Path | str] = (),
    stand: str | None = None,
) -> pathlib.Path:
    """Copy a run's best parameters, with what loads them, into a small policy folder.

    ``dest`` gets ``config.json``, ``env.json``, the stage's ``best/`` checkpoint, where given
    ``eval.json`` (evaluation figures), and :data:`POLICY_FILE` where the rule it acts by is
    not its config's ``loop.eval_mirror``, there are ``members`` or the stand rule is not its
    ``loop.eval_stand``; :func:`load_policy` reads
    it like a run directory. Shipped policies are exported into ``POLICIES_DIR/<robot>/<task>``.

    Args:
        run_dir: a run directory.
        dest: the new folder; it must not exist (nothing is overwritten).
        figures: evaluation figures to keep beside it (``bipedrl eval --json``).
        stage: which stage's best (default: the last stage that has one).
        mirror: the rule of :data:`bipedrl.config.Q_RULES` the exported policy acts by
            (default: the run's own, as :func:`load_policy` finds it).
        members: further run directories (or policy folders) whose best networks join an
            ensemble with ``run_dir``'s: each is exported into ``dest/members/<k>`` and the
            policy averages the action values of all of them (:func:`ensemble_q`).
        stand: the rule of :data:`STAND_RULES` it acts by on its goal (default: the run's
            own, as :func:`load_policy` finds it).

    Returns:
        ``dest``.

    Raises:
        CheckpointError: no loadable best checkpoint in ``run_dir`` or a member, or a member
            of another robot, observation, network or task (nothing is left at ``dest``).
        FileExistsError: ``dest`` exists.
        ValueError: ``mirror`` or ``stand`` is not one of its rules, or ``run_dir`` is itself
            an ensemble.
    """
    if mirror is not None:
        _validate.choice("mirror", mirror, Q_RULES)
    if stand is not None:
        _validate.choice("stand", stand, STAND_RULES)
    run_dir, dest = pathlib.Path(run_dir), pathlib.Path(dest)
    pol = load_policy(run_dir, stage=stage)
    if pol.networks > 1:
        raise ValueError(f"{run_dir}: an ensemble of {pol.networks} networks; export its members")
    rule = pol.mirror if mirror is None else mirror
    stand_rule = pol.stand if stand is None else stand
    if dest.exists():
        raise FileExistsError(f"{dest}: exists; export into a new folder")
    source = checkpoint.stage_dir(run_dir, pol.stage, pol.task)
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / source.name).mkdir(parents=True)
        for name in ("config.json", "env.json"):
            shutil.copy2(run_dir / name, tmp / name)
        shutil.copytree(source / "best", tmp / source.name / "best")
        if figures is not None:
            (tmp / "eval.json").write_text(json.dumps(figures, indent=1) + "\n")
        ensemble = [f"members/{k}" for k in range(1, len(members) + 1)]
        for member, folder in zip(members, ensemble, strict=True):
            export_policy(member, tmp / folder)
        spec: dict[str, Any] = {"mirror": rule}
        if ensemble:
            spec["ensemble"] = ensemble
        if stand_rule != pol.config.loop.eval_stand:
            spec["stand"] = stand_rule
        if len(spec) > 1 or rule != pol.config.loop.eval_mirror:
            (tmp / POLICY_FILE).write_text(json.dumps(spec) + "\n")
        if ensemble:
            load_policy(tmp)  # the members fit the folder's network
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    tmp.rename(dest)
    return dest
