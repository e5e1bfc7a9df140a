"""Stand-alone policies: the best parameters of a run (or a shipped policy) as ``obs -> action``."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
from typing import Any

import jax
import jax.numpy as jnp

from bipedrl import _validate, checkpoint, dqn, evaluate, symmetry
from bipedrl.config import Q_RULES, TrainConfig

#: Shipped policies live in ``bipedrl/policies/<robot>/<task>/`` (each a run directory).
POLICIES_DIR = pathlib.Path(__file__).parent / "policies"

#: Optional file of a run directory or policy folder: ``{"mirror": RULE}``, the rule of
#: :data:`bipedrl.config.Q_RULES` the policy acts by when loaded (absent: the run's
#: ``loop.eval_mirror``, the rule its best parameters were chosen by).
POLICY_FILE = "policy.json"


@dataclasses.dataclass(frozen=True, eq=False)
class Policy:
    """A greedy policy; call it with observations ``(D,)`` or ``(B, D)`` for actions ``()`` or
    ``(B,)`` (int32). It works inside ``jax.jit`` and ``jax.vmap``.

    Attributes:
        params: the online network's parameters.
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

    def __post_init__(self) -> None:
        _validate.choice("mirror", self.mirror, Q_RULES)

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
        """``(params, obs (B, D)) -> (B, num_actions)`` joint-action values, mirror included."""
        learner = dqn.make_learner(self.config.dqn, self.num_actions, self.motors)
        if self.mirror == "off":
            return learner.q_values
        m = symmetry.robot_mirror(self.robot)
        return symmetry.symmetric_q(learner.q_values, m, self.mirror)

    def __call__(self, obs: jax.Array) -> jax.Array:
        obs = jnp.asarray(obs)
        batch = obs[None] if obs.ndim == 1 else obs
        if self.mirror == "off":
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


def _read_mirror(run_dir: pathlib.Path, default: str) -> str:
    """The mirror rule of ``run_dir``'s :data:`POLICY_FILE` (``default`` without one).

    Raises:
        CheckpointError: the file is not JSON of the form ``{"mirror": RULE}``, naming the
            allowed rules.
    """
    path = run_dir / POLICY_FILE
    if not path.is_file():
        return default
    try:
        spec = json.loads(path.read_text())
    except ValueError as e:
        raise checkpoint.CheckpointError(f"{path}: not JSON ({e})") from e
    if not (isinstance(spec, dict) and set(spec) == {"mirror"}) or spec["mirror"] not in Q_RULES:
        raise checkpoint.CheckpointError(
            f'{path}: must be {{"mirror": RULE}} with RULE one of {", ".join(Q_RULES)};'
            f" got {spec!r}"
        )
    return spec["mirror"]


def load_policy(
    name_or_dir: str | pathlib.Path, stage: int | None = None, env: Any = None
) -> Policy:
    """The best evaluated parameters of a run as a stand-alone :class:`Policy`, acting by the
    mirror rule of its :data:`POLICY_FILE`, else the one its evaluations chose it by
    (``loop.eval_mirror``).

    Args:
        name_or_dir: a run directory, or a shipped policy's name such as ``"biped4/front"``.
        stage: which stage's best (default: the last stage that has one).
        env: if given, the environment the policy will act in (see :meth:`Policy.check_env`).

    Raises:
        CheckpointError: missing, damaged or foreign run or checkpoint.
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
    mirror = _read_mirror(run_dir, cfg.loop.eval_mirror)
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
        )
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
) -> pathlib.Path:
    """Copy a run's best parameters, with what loads them, into a small policy folder.

    ``dest`` gets ``config.json``, ``env.json``, the stage's ``best/`` checkpoint, where given
    ``eval.json`` (evaluation figures), and :data:`POLICY_FILE` where the rule it acts by is
    not its config's ``loop.eval_mirror``; :func:`load_policy` reads it like a run directory.
    Shipped policies are exported into ``POLICIES_DIR/<robot>/<task>``.

    Args:
        run_dir: a run directory.
        dest: the new folder; it must not exist (nothing is overwritten).
        figures: evaluation figures to keep beside it (``bipedrl eval --json``).
        stage: which stage's best (default: the last stage that has one).
        mirror: the rule of :data:`bipedrl.config.Q_RULES` the exported policy acts by
            (default: the run's own, as :func:`load_policy` finds it).

    Returns:
        ``dest``.

    Raises:
        CheckpointError: no loadable best checkpoint in ``run_dir``.
        FileExistsError: ``dest`` exists.
        ValueError: ``mirror`` is not one of the rules.
    """
    if mirror is not None:
        _validate.choice("mirror", mirror, Q_RULES)
    run_dir, dest = pathlib.Path(run_dir), pathlib.Path(dest)
    pol = load_policy(run_dir, stage=stage)
    rule = pol.mirror if mirror is None else mirror
    if dest.exists():
        raise FileExistsError(f"{dest}: exists; export into a new folder")
    source = checkpoint.stage_dir(run_dir, pol.stage, pol.task)
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / source.name).mkdir(parents=True)
    for name in ("config.json", "env.json"):
        shutil.copy2(run_dir / name, tmp / name)
    shutil.copytree(source / "best", tmp / source.name / "best")
    if figures is not None:
        (tmp / "eval.json").write_text(json.dumps(figures, indent=1) + "\n")
    if rule != pol.config.loop.eval_mirror:
        (tmp / POLICY_FILE).write_text(json.dumps({"mirror": rule}) + "\n")
    tmp.rename(dest)
    return dest
