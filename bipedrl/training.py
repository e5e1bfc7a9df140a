"""The trainer: one jitted chunk of acting, stepping, storing and learning; a short host loop.

A chunk is a ``lax.scan`` over ``loop.chunk_steps`` vector steps of: act (epsilon-greedy
learner, or the previous generation's greedy policy plus a little noise) -> ``env.step`` on
every environment -> replay ``add`` (the next observation from before the reset) ->
auto-reset of finished episodes with fresh goals -> ``updates_per_step`` x (``sample`` ->
``update``). It compiles once per stage and is reused for every chunk. Between chunks the host
evaluates, logs and checkpoints; nothing large leaves the device.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pathlib
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from bipedrl import checkpoint, distributed, dqn, encoding, evaluate, replay, symmetry
from bipedrl import config as config_lib
from bipedrl.batching import cpu_limit, vmap_envs
from bipedrl.config import LoopConfig, StageConfig, TrainConfig
from bipedrl.env import make_env
from bipedrl.policy import (
    ensemble_q,
    load_policy,
    network_differences,
    resolve,
    stand_q,
    write_env_spec,
)
from bipedrl.runlog import RunLogger


@struct.dataclass
class TrainState:
    """Everything a chunk carries.

    Attributes:
        env_state: batched Brax state of ``num_envs`` environments.
        buffer: the replay buffer.
        learner: online and target parameters, optimiser state, update count.
        key: raw ``uint32[2]`` PRNG key (split, never rebound to a constant).
        transitions: environment transitions collected in this stage.
        episodes: episodes finished in this stage.
    """

    env_state: State
    buffer: replay.ReplayState
    learner: dqn.DQNState
    key: jax.Array
    transitions: jax.Array
    episodes: jax.Array


class Chunk(NamedTuple):
    """A compiled chunk and how many times its Python body was traced."""

    run: Callable[[TrainState, Any], tuple[TrainState, dict[str, jax.Array]]]
    traces: Callable[[], int]


def learning_starts(cfg: TrainConfig) -> int:
    """Transitions in the buffer before gradient updates begin."""
    rows = cfg.replay.rows(cfg.loop.num_envs)
    floor = max(cfg.dqn.random_steps, cfg.dqn.batch_size, cfg.dqn.n_step * cfg.loop.num_envs)
    return min(floor, rows * cfg.loop.num_envs)


def _where_done(done: jax.Array, fresh: Any, old: Any) -> Any:
    def pick(x: jax.Array, y: jax.Array) -> jax.Array:
        return jnp.where(done.reshape(done.shape + (1,) * (x.ndim - done.ndim)), x, y)

    return jax.tree.map(pick, fresh, old)


def _finite_rows(tree: Any, n: int) -> jax.Array:
    """``(n,)`` bool: every float value of row ``i`` of every leaf is finite."""
    ok = jnp.ones((n,), bool)
    for x in jax.tree.leaves(tree):
        if jnp.issubdtype(x.dtype, jnp.inexact):
            ok &= jnp.all(jnp.isfinite(x.reshape(n, -1)), axis=1)
    return ok


def _zero_nonfinite(tree: Any) -> Any:
    def fix(x: jax.Array) -> jax.Array:
        if not jnp.issubdtype(x.dtype, jnp.inexact):
            return x
        return jnp.where(jnp.isfinite(x), x, jnp.zeros((), x.dtype))

    return jax.tree.map(fix, tree)


def state_specs() -> TrainState:
    """Partition specs of a :class:`TrainState` over the mesh axis (a pytree prefix).

    The environments and the replay buffer's environment columns are split over
    :data:`distributed.AXIS`; the learner, key and counters are replicated.
    """
    one = PartitionSpec()
    return TrainState(
        env_state=PartitionSpec(distributed.AXIS),
        buffer=replay.ReplayState(
            data=PartitionSpec(None, distributed.AXIS),
            final=PartitionSpec(None, distributed.AXIS),
            pending=PartitionSpec(distributed.AXIS),
            head=PartitionSpec(distributed.AXIS),
            row=one,
            filled=one,
        ),
        learner=one,
        key=one,
        transitions=one,
        episodes=one,
    )


def state_shardings(mesh: Mesh) -> TrainState:
    """:func:`state_specs` as :class:`NamedSharding` of ``mesh`` (a pytree prefix)."""
    return jax.tree.map(
        lambda spec: NamedSharding(mesh, spec),
        state_specs(),
        is_leaf=lambda x: isinstance(x, PartitionSpec),
    )


def obs_storage(env: Env, compact: bool) -> tuple[Callable[[Any], Any], Callable[[Any], Any]]:
    """How observations enter the replay buffer and leave it: ``(pack, unpack)``.

    Identity functions, unless ``compact`` (``replay.compact_obs``) and ``env`` is a biped
    with the rich observation: then :func:`replay.pack_obs` over its flags and
    :func:`replay.unpack_obs`. The binary state is int8 already and stays as it is.

    Raises:
        ValueError: ``compact`` with an environment that is not a biped (no flag layout).
    """
    identity = lambda x: x  # noqa: E731
    env_cfg = getattr(env, "cfg", None)
    if not compact or getattr(env_cfg, "observation", None) == "binary":
        return identity, identity
    if env_cfg is None or not hasattr(env, "motors"):
        raise ValueError(
            f"replay.compact_obs=true needs a biped environment (bipedrl.make_env); "
            f"{type(env).__name__} has no flag layout to keep exact"
        )
    flags = encoding.size(env.motors)
    return (lambda obs: replay.pack_obs(obs, flags)), replay.unpack_obs


def truncation_gap(env: Env, cfg: TrainConfig) -> int:
    """The fewest steps between two truncated steps of one environment, for
    :func:`replay.init`: the biped's episode length; 1 for an environment that does not say;
    the buffer's rows when nothing is stored as truncated (``loop.bootstrap_on_timeout``
    off makes every episode end a terminal step).
    """
    rows = cfg.replay.rows(cfg.loop.num_envs)
    if not cfg.loop.bootstrap_on_timeout:
        return rows
    length = getattr(env, "episode_length", None)
    return length if isinstance(length, int) and length >= 1 else 1


def _mirror_of(env: Env, field: str = "dqn.mirror=true") -> symmetry.Mirror:
    spec = getattr(env, "spec", None)
    if spec is None:
        raise ValueError(
            f"{field} needs a biped environment (bipedrl.make_env); "
            f"{type(env).__name__} has no robot to mirror"
        )
    return symmetry.motor_mirror(spec.model, spec.name)


def eval_q_values(
    env: Env, learner: dqn.Learner, rule: str, networks: int = 1
) -> evaluate.QFunction:
    """The action values the stage's evaluations act by: ``(params, obs (B, D)) -> (B, A)``,
    the network's own (``rule`` ``off``) or :func:`bipedrl.symmetry.symmetric_q`'s by
    ``rule`` (``loop.eval_mirror``). With ``networks`` > 1, ``params`` are that many
    networks stacked on a leading axis and the rule applies to the mean of their values
    (:func:`bipedrl.policy.ensemble_q`), as in a shipped ensemble."""
    q_values = learner.q_values if networks == 1 else ensemble_q(learner.q_values)
    if rule == "off":
        return q_values
    return symmetry.symmetric_q(q_values, _mirror_of(env, f"loop.eval_mirror={rule}"), rule)


def judged_q_values(
    env: Env, learner: dqn.Learner, loop: LoopConfig, networks: int = 1
) -> evaluate.QFunction:
    """The action values of the policy a run is judged by: :func:`eval_q_values` under
    ``loop.eval_mirror`` (of ``networks`` stacked networks), then
    :func:`bipedrl.policy.stand_q` under ``loop.eval_stand``.

    Raises:
        ValueError: a stand rule other than ``off`` for an environment without motors,
            naming ``loop.eval_stand``.
    """
    q_values = eval_q_values(env, learner, loop.eval_mirror, networks)
    try:
        return stand_q(q_values, int(getattr(env, "motors", 0)), loop.eval_stand)
    except ValueError as e:
        raise ValueError(f"loop.eval_stand={loop.eval_stand!r}: {e}") from None


def teacher_actions(
    env: Env, learner: dqn.Learner, loop: LoopConfig, networks: int = 1
) -> Callable[[Any, jax.Array], jax.Array]:
    """The teacher's greedy joint actions the margin loss (``dqn.teacher_margin``) holds the
    learner to: ``(teacher_params, obs (B, D)) -> (B,) int32``, the argmax of
    :func:`judged_q_values`, so by the mirror and stand rules the run is judged by
    (``loop.eval_mirror``, ``loop.eval_stand``; ``benchmarks/gpu_generations.sh`` sets them
    to the teacher's own) rather than the teacher's network alone; of ``networks`` stacked
    networks (``teacher_ensemble``), by the mean of their values."""
    q_values = judged_q_values(env, learner, loop, networks)
    return lambda params, obs: jnp.argmax(q_values(params, obs), axis=-1).astype(jnp.int32)


def behaviour(env: Env, learner: dqn.Learner, loop: LoopConfig, networks: int = 1) -> dqn.ActFn:
    """The epsilon-greedy policy by which a run's robots collect transitions, learner and
    teacher alike: ``(params, obs (B, D), key, epsilon) -> (B,) int32``. The network alone
    (``learner.act``), or with ``loop.act_mirror`` the greedy actions of
    :func:`eval_q_values` under ``loop.eval_mirror``, the policy the run is judged by. With
    ``networks`` > 1 (an ensemble teacher, ``params`` stacked), the greedy actions of the
    mean of their values, mirrored only with ``loop.act_mirror``."""
    if not loop.act_mirror and networks == 1:
        return learner.act
    q_values = eval_q_values(env, learner, loop.eval_mirror if loop.act_mirror else "off", networks)

    def act(params: Any, obs: jax.Array, key: jax.Array, eps: jax.Array | float) -> jax.Array:
        q = q_values(params, obs)
        return dqn.explore(jnp.argmax(q, axis=-1), key, eps, q.shape[-1])

    return act


def make_chunk(
    env: Env,
    learner: dqn.Learner,
    cfg: TrainConfig,
    stage: StageConfig,
    teacher: bool,
    mesh: Mesh | None = None,
    teacher_networks: int = 1,
) -> Chunk:
    """Build the jitted chunk of one stage, run on every device of ``mesh``.

    Each device steps ``num_envs / D`` environments, writes their columns of the buffer,
    samples ``batch_size / D`` transitions from its own columns, and applies the gradient
    averaged over the devices, so the replicated learner stays identical everywhere
    (``learner`` must be built with ``axis_name=distributed.AXIS``). One device is a mesh of
    one on the same path.

    Args:
        env: a Brax-style environment with int actions and ``num_actions``.
        learner: the learner.
        cfg: the run configuration.
        stage: the stage (its teacher settings).
        teacher: whether a teacher's parameters act (generations after the first).
        mesh: the 1-D device mesh (default: :func:`distributed.make_mesh`, every device).
        teacher_networks: networks stacked on the leading axis of the teacher's parameters
            (``teacher_ensemble``), which act and teach by the mean of their values; 1 for
            one network.

    Returns:
        A :class:`Chunk` whose ``run(state, teacher_params)`` donates ``state``.
    """
    if learner.axis_name != distributed.AXIS:
        raise ValueError(
            f"make_chunk needs a learner built with axis_name={distributed.AXIS!r} (got "
            f"{learner.axis_name!r}): without it the devices' gradients are not averaged"
        )
    mesh = mesh if mesh is not None else distributed.make_mesh()
    devices = mesh.size
    distributed.check_divisible(cfg.loop.num_envs, cfg.dqn.batch_size, devices)
    n = cfg.loop.num_envs // devices  # environments per device
    d = cfg.dqn
    local_batch = d.batch_size // devices
    starts = learning_starts(cfg)
    limit = cpu_limit(env)
    reset = vmap_envs(env.reset, limit)
    step = vmap_envs(env.step, limit)
    traces = [0]

    mirror = _mirror_of(env) if d.mirror else None
    act_by = behaviour(env, learner, cfg.loop)
    # One network acts by the learner's own function; an ensemble needs its own (stacked).
    act_teacher = (
        act_by if teacher_networks == 1 else behaviour(env, learner, cfg.loop, teacher_networks)
    )
    teach = (
        teacher_actions(env, learner, cfg.loop, teacher_networks)
        if teacher and d.teacher_margin > 0
        else None
    )
    pack, unpack = obs_storage(env, cfg.replay.compact_obs)

    def updates(
        learner_state: dqn.DQNState, buffer: replay.ReplayState, key: jax.Array, teacher_params: Any
    ):
        def one(ls: dqn.DQNState, k: jax.Array):
            if mirror is not None:
                k, k_flip = jax.random.split(k)
            batch = replay.sample(buffer, k, local_batch, d.n_step, d.gamma, d.absorbing_terminal)
            batch = batch._replace(obs=unpack(batch.obs), next_obs=unpack(batch.next_obs))
            if mirror is not None:
                batch = symmetry.mirror_batch(batch, k_flip, mirror)
            taught = None if teach is None else teach(teacher_params, batch.obs)
            return learner.update(ls, batch, taught)

        ls, m = jax.lax.scan(one, learner_state, jax.random.split(key, d.updates_per_step))
        return ls, jax.tree.map(jnp.mean, m)

    def vector_step(s: TrainState, teacher_params: Any):
        key, *local = jax.random.split(s.key, 5)
        # The key is replicated; each device draws its own actions, resets and samples.
        here = jax.lax.axis_index(distributed.AXIS)
        k_act, k_teach, k_reset, k_upd = (jax.random.fold_in(k, here) for k in local)
        obs = s.env_state.obs
        if teacher:
            taught = act_teacher(teacher_params, obs, k_teach, stage.teacher_epsilon)
            handed = (stage.handover_steps > 0) & (s.transitions >= stage.handover_steps)
            late = act_by(s.learner.params.online, obs, k_act, d.epsilon_end)
            act = jnp.where(handed, late, taught)
            # The random-action rate that acted, for the metrics: not the epsilon schedule.
            eps = jnp.where(handed, d.epsilon_end, stage.teacher_epsilon)
        else:
            eps = dqn.epsilon(d, s.transitions)
            act = act_by(s.learner.params.online, obs, k_act, eps)
        nxt = step(s.env_state, act)
        # A non-finite observation or reward ends that episode like a physics fault: it is
        # stored zeroed as a terminal transition and never reaches the buffer as NaN.
        fault = ~(_finite_rows(nxt.obs, n) & jnp.isfinite(nxt.reward))
        reward = jnp.where(fault, 0.0, nxt.reward).astype(jnp.float32)
        done = (nxt.done > 0) | fault
        trunc = (nxt.info.get("truncation", jnp.zeros_like(nxt.done)) > 0) & ~fault
        terminal = done & ~trunc if cfg.loop.bootstrap_on_timeout else done
        buffer = replay.add(
            s.buffer,
            replay.Transition(
                obs=pack(_zero_nonfinite(obs)),
                action=act,
                reward=reward,
                next_obs=pack(_zero_nonfinite(nxt.obs)),
                terminal=terminal,
                done=done,
            ),
        )
        env_state = _where_done(done, reset(jax.random.split(k_reset, n)), nxt)
        ready = buffer.filled * cfg.loop.num_envs >= starts
        zero_metrics = jax.tree.map(
            lambda x: jnp.zeros(x.shape, x.dtype),
            jax.eval_shape(updates, s.learner, buffer, k_upd, teacher_params)[1],
        )
        learner_state, m = jax.lax.cond(
            ready,
            lambda: updates(s.learner, buffer, k_upd, teacher_params),
            lambda: (s.learner, zero_metrics),
        )
        metric = lambda name: jnp.sum(nxt.metrics.get(name, jnp.zeros_like(nxt.reward)) * done)  # noqa: E731
        totals = jax.lax.psum(
            {
                "reward": jnp.sum(reward),
                "ended": jnp.sum(done.astype(jnp.float32)),
                "ended_success": metric("success"),
                "ended_fall": metric("fall"),
                "ended_reward": jnp.sum(reward * done),
                "nonfinite": jnp.sum(
                    jnp.maximum(nxt.metrics.get("nonfinite", jnp.zeros_like(reward)), fault)
                ),
                "episodes": jnp.sum(done).astype(jnp.int32),
            },
            distributed.AXIS,
        )
        episodes = totals.pop("episodes")
        totals["reward"] = totals["reward"] / cfg.loop.num_envs
        out = {**m, **totals, "updated": ready.astype(jnp.float32), "epsilon": eps}
        new = TrainState(
            env_state=env_state,
            buffer=buffer,
            learner=learner_state,
            key=key,
            transitions=s.transitions + cfg.loop.num_envs,
            episodes=s.episodes + episodes,
        )
        return new, out

    def chunk(s: TrainState, teacher_params: Any):
        traces[0] += 1
        s, per_step = jax.lax.scan(
            lambda c, _: vector_step(c, teacher_params), s, None, length=cfg.loop.chunk_steps
        )
        sums = ("ended", "ended_success", "ended_fall", "ended_reward", "nonfinite", "updated")
        out = {k: jnp.sum(v) if k in sums else jnp.mean(v) for k, v in per_step.items()}
        out["epsilon"] = per_step["epsilon"][-1]
        # Losses averaged only over the steps that updated.
        w = per_step["updated"]
        for k in ("loss", "q_mean", "td_abs_mean", "grad_norm", "margin_loss", "teacher_agreement"):
            if k in per_step:
                out[k] = jnp.sum(per_step[k] * w) / jnp.maximum(jnp.sum(w), 1.0)
        return s, out

    specs = state_specs()
    # check_vma=False: MJX's solver mixes per-device and replicated values in lax.cond
    # branches, which the varying-axes type check refuses; the learner's replication rests
    # on the gradient pmean instead (tests/test_distributed.py checks it).
    sharded = jax.shard_map(
        chunk,
        mesh=mesh,
        in_specs=(specs, PartitionSpec()),
        out_specs=(specs, PartitionSpec()),
        check_vma=False,
    )
    return Chunk(run=jax.jit(sharded, donate_argnums=0), traces=lambda: traces[0])


def init_state(
    env: Env,
    learner: dqn.Learner,
    cfg: TrainConfig,
    key: jax.Array,
    mesh: Mesh | None = None,
) -> TrainState:
    """A fresh :class:`TrainState` laid out over ``mesh`` (:func:`state_shardings`; default
    every device).

    Every process of a multi-process run computes the same state from the same ``key``.
    """
    n = cfg.loop.num_envs
    pack, _ = obs_storage(env, cfg.replay.compact_obs)

    def build(key: jax.Array) -> TrainState:
        k_env, k_net, k_run = jax.random.split(key, 3)
        env_state = vmap_envs(env.reset, cpu_limit(env))(jax.random.split(k_env, n))
        obs1 = pack(jax.tree.map(lambda x: x[0], env_state.obs))
        example = replay.Transition(
            obs=obs1,
            action=jnp.zeros((), jnp.int32),
            reward=jnp.zeros((), jnp.float32),
            next_obs=obs1,
            terminal=jnp.zeros((), bool),
            done=jnp.zeros((), bool),
        )
        return TrainState(
            env_state=env_state,
            buffer=replay.init(example, cfg.replay.rows(n), n, truncation_gap(env, cfg)),
            learner=learner.init(k_net, env_state.obs[:1]),
            key=k_run,
            transitions=jnp.int32(0),
            episodes=jnp.int32(0),
        )

    mesh = mesh if mesh is not None else distributed.make_mesh()
    return jax.jit(build, out_shardings=state_shardings(mesh))(np.asarray(key))


class StageResult(NamedTuple):
    """What one stage left: its folder and the best evaluation's metrics."""

    stage: int
    task: str
    path: pathlib.Path
    best: dict[str, Any] | None


class RunError(ValueError):
    """A run directory that cannot be used as asked (exists, unwritable, incompatible)."""


def prepare_run_dir(
    cfg: TrainConfig | None, workdir: pathlib.Path | str, resume: bool, overwrite: bool
) -> tuple[TrainConfig, pathlib.Path]:
    """Check the run directory before anything is written; return the config to use.

    Raises:
        RunError: a directory that holds a run (without ``resume`` or ``overwrite``),
            ``resume`` of a missing or different run, an unwritable location.
    """
    run_dir = pathlib.Path(workdir)
    saved = run_dir / "config.json"
    if resume and overwrite:
        raise RunError("--resume and --overwrite cannot be used together")
    if resume:
        if not saved.is_file():
            raise RunError(f"{run_dir}: nothing to resume (no config.json)")
        old = checkpoint.read_config(run_dir)
        if cfg is not None and cfg != old:
            diff = _diff(config_lib.to_dict(old), config_lib.to_dict(cfg))
            raise RunError(f"{run_dir}: --resume with a different config ({'; '.join(diff)})")
        return old, run_dir
    if cfg is None:
        raise RunError("a config is needed unless resuming")
    replace = run_dir.exists() and any(run_dir.iterdir())
    if replace:
        if not saved.is_file():
            raise RunError(f"{run_dir}: exists, is not empty and is not a bipedrl run; not touched")
        if not overwrite:
            raise RunError(f"{run_dir}: already holds a run; use --resume or --overwrite")
    # Every process has checked before the first one changes anything.
    distributed.barrier("run-dir-checked")
    if distributed.is_primary():
        try:
            if replace:
                shutil.rmtree(run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
            tmp = run_dir / "config.json.tmp"
            tmp.write_text(config_lib.to_json(cfg))
            tmp.replace(saved)
        except OSError as e:
            raise RunError(f"{run_dir}: cannot write the run directory ({e.strerror})") from e
    distributed.barrier("run-dir-ready")
    return cfg, run_dir


def _diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _diff(x, y, f"{prefix}{k}.")
        elif x != y:
            out.append(f"{prefix}{k}: saved {x!r}, given {y!r}")
    return out


def stage_env(cfg: TrainConfig, stage: StageConfig) -> Env:
    """The biped environment of a stage (the run's env config with the stage's task)."""
    goals = cfg.env.goals if stage.task == cfg.env.task else ()
    env_cfg = dataclasses.replace(cfg.env, task=stage.task, goals=goals)
    return make_env(**{f.name: getattr(env_cfg, f.name) for f in dataclasses.fields(env_cfg)})


def train(
    cfg: TrainConfig | None,
    workdir: pathlib.Path | str,
    env: Env | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> list[StageResult]:
    """Train every stage of ``cfg`` and leave a complete run directory.

    Args:
        cfg: the run configuration (``None`` with ``resume`` takes the saved one).
        workdir: the run directory.
        env: any Brax-style environment with int actions, ``num_actions`` and
            ``episode_length`` (default: the biped of ``cfg.env`` with each stage's task).
        resume: continue the run in ``workdir`` from its latest checkpoints.
        overwrite: replace a run already in ``workdir``.
        progress: show a progress line on stderr.

    Returns:
        One :class:`StageResult` per stage.

    Raises:
        RunError: an unusable run directory (see :func:`prepare_run_dir`).
        ValueError: a ``cfg.teacher`` that cannot teach the run (see :func:`check_teacher`),
            refused before the run directory is touched.
        NonFiniteError: a non-finite loss or parameters; the checkpoints are left as they were.
        KeyboardInterrupt: Ctrl-C or SIGTERM (in the main thread); ``latest`` then holds the
            last completed chunk, and ``resume`` continues from it.
    """
    mesh = distributed.make_mesh()
    if cfg is not None:
        distributed.check_divisible(cfg.loop.num_envs, cfg.dqn.batch_size, mesh.size)
        check_teacher(cfg)  # before the run directory is touched
    saved_only = cfg is None
    cfg, run_dir = prepare_run_dir(cfg, workdir, resume, overwrite)
    if saved_only:
        check_teacher(cfg)
    root = jax.random.PRNGKey(cfg.loop.seed)
    results: list[StageResult] = []
    teacher_params = None
    interrupts = Interrupts()
    primary = distributed.is_primary()
    with interrupts, RunLogger(run_dir, progress=progress and primary, write=primary) as log:
        for index, stage in enumerate(cfg.stage_plan()):
            result, teacher_params = _train_stage(
                cfg,
                run_dir,
                index,
                stage,
                env,
                teacher_params,
                jax.random.fold_in(root, index),
                log,
                interrupts,
                mesh,
            )
            results.append(result)
        log.plot()
    return results


CONFIRMED = ("score", "success_rate", "fall_rate")
"""The figures of a confirming evaluation kept in the log, as ``eval/confirm_<name>``."""


def judge(
    evaluator: Callable[[Any, jax.Array], dict[str, Any]],
    params: Any,
    key: jax.Array,
    best_score: float | None,
    confirm: bool = False,
) -> tuple[dict[str, Any], float | None]:
    """Evaluate ``params`` and decide whether they replace the best (``loop.eval_confirm``).

    Args:
        evaluator: ``(params, key) -> figures`` (``bipedrl.evaluate.make_evaluator``), whose
            ``"score"`` is the paper's normalised score, in ``[-1, 1]``.
        params: the network's parameters.
        key: the evaluation's PRNG key; a confirming evaluation folds 1 into it.
        best_score: the best's score so far, ``None`` before the first evaluation.
        confirm: run an evaluation that beats ``best_score`` again, and judge by the mean.

    Returns:
        The figures on the host (with ``confirm_score``, ``confirm_success_rate``,
        ``confirm_fall_rate`` and ``confirmed_score``, the mean, where a second evaluation
        ran), and the new best score, or ``None`` if ``params`` are not the new best.
    """
    ev = distributed.to_host(evaluator(params, np.asarray(key)))
    score = float(ev["score"])
    if best_score is not None and score <= best_score:
        return ev, None
    if not confirm:
        return ev, score
    again = distributed.to_host(evaluator(params, np.asarray(jax.random.fold_in(key, 1))))
    score = (score + float(again["score"])) / 2.0
    ev = {**ev, **{f"confirm_{k}": again[k] for k in CONFIRMED}, "confirmed_score": score}
    return ev, score if best_score is None or score > best_score else None


def _train_stage(
    cfg: TrainConfig,
    run_dir: pathlib.Path,
    index: int,
    stage: StageConfig,
    env: Env | None,
    teacher_params: Any,
    key: jax.Array,
    log: RunLogger,
    interrupts: Interrupts,
    mesh: Mesh,
) -> tuple[StageResult, Any]:
    env = env if env is not None else stage_env(cfg, stage)
    primary = distributed.is_primary()
    if primary:
        write_env_spec(run_dir, env)
    motors = int(getattr(env, "motors", 0))
    learner = dqn.make_learner(cfg.dqn, int(env.num_actions), motors, axis_name=distributed.AXIS)
    path = checkpoint.stage_dir(run_dir, index, stage.task)
    ckpt = checkpoint.StageCheckpoints(path)
    done_marker = path / "done.json"
    try:
        k_init, k_eval = jax.random.split(key)
        state = init_state(env, learner, cfg, k_init, mesh)
        if done_marker.is_file():
            params, best = ckpt.restore_best(state.learner.params.online)
            return StageResult(index, stage.task, path, best), params
        own, networks = teacher_params, 1
        if index == 0 and cfg.teacher:
            teacher_params, own, networks = _teacher_params(cfg, env, state.learner.params.online)
        if teacher_params is not None and stage.init_from_teacher:
            # Copies: the chunk donates its state, and the teacher's own buffers act beside it.
            start = dqn.OnlineAndTarget(
                online=jax.tree.map(jnp.copy, own), target=jax.tree.map(jnp.copy, own)
            )
            state = state.replace(learner=state.learner.replace(params=start))
        state, evals, best_score, wall_before = _resume(ckpt, state)
        chunk = make_chunk(env, learner, cfg, stage, teacher_params is not None, mesh, networks)
        evaluator = jax.jit(
            evaluate.make_evaluator(
                env, judged_q_values(env, learner, cfg.loop), cfg.loop.eval_episodes, mesh=mesh
            )
        )
        teacher_arg = teacher_params if teacher_params is not None else np.zeros((), np.float32)
        transitions = int(distributed.to_host(state.transitions))
        log.start_stage(index, stage.task, stage.total_steps, transitions)
        # wall_s counts the stage's training seconds over all its processes (resumes).
        t0 = time.perf_counter() - wall_before
        next_eval = (transitions // cfg.loop.eval_every + 1) * cfg.loop.eval_every
        saved = transitions
        try:
            while transitions < stage.total_steps:
                t_chunk = time.perf_counter()
                state, m = chunk.run(state, teacher_arg)
                m, transitions, episodes = distributed.to_host(
                    (m, state.transitions, state.episodes)
                )
                transitions, episodes = int(transitions), int(episodes)
                now = time.perf_counter()
                wall_s = now - t0
                _check_finite(m, state, ckpt)
                row = {"train/" + k: float(v) for k, v in m.items()}
                # The first chunk of a process includes compilation.
                row["train/chunk_s"] = now - t_chunk
                row["train/steps_per_s"] = cfg.loop.chunk_transitions() / (now - t_chunk)
                meta = {"transitions": transitions, "episodes": episodes}
                final = transitions >= stage.total_steps
                if transitions >= next_eval or final:
                    next_eval = (transitions // cfg.loop.eval_every + 1) * cfg.loop.eval_every
                    t_eval = time.perf_counter()
                    ev, score = judge(
                        evaluator,
                        state.learner.params.online,
                        jax.random.fold_in(k_eval, evals),
                        best_score,
                        confirm=cfg.loop.eval_confirm,
                    )
                    row["eval/seconds"] = time.perf_counter() - t_eval
                    ev_row = {"eval/" + k: _scalar(v) for k, v in ev.items()}
                    row.update(ev_row)
                    meta.update(ev_row)
                    if score is not None:
                        # Bookkeeping inside the block: a signal held back during the save
                        # is raised at its end, and must find the save recorded.
                        with interrupts.deferred():
                            ckpt.save_best(transitions, state.learner.params.online, meta)
                            best_score = score
                        row["eval/new_best"] = 1.0
                    evals += 1
                # Every chunk, so that a crash loses at most the chunk in flight. The log row
                # is written in the same deferred block: a signal during the save must not
                # leave a checkpoint whose chunk the metrics never record.
                with interrupts.deferred():
                    ckpt.save_latest(
                        transitions,
                        _resumable(state),
                        {"evals": evals, "best_score": best_score, "wall_s": wall_s, **meta},
                    )
                    saved = transitions
                    log.record(
                        stage=index,
                        task=stage.task,
                        transitions=transitions,
                        episodes=episodes,
                        wall_s=wall_s,
                        values=row,
                    )
        except KeyboardInterrupt:
            with interrupts.deferred():
                _save_interrupted(ckpt, state, saved, evals, best_score, time.perf_counter() - t0)
            raise
        if primary:
            done_marker.write_text(json.dumps({"best_score": best_score}))
        distributed.barrier(f"stage{index}-done")
        params, best = ckpt.restore_best(state.learner.params.online)
        log.end_stage()
        return StageResult(index, stage.task, path, best), params
    finally:
        ckpt.close()


def check_teacher(cfg: TrainConfig) -> None:
    """Refuse a ``cfg.teacher`` that is missing or cannot teach ``cfg`` (``""`` passes).

    Raises:
        ValueError: no such policy or run, or one of another robot, observation or network.
    """
    if not cfg.teacher:
        return
    try:
        theirs = checkpoint.read_config(resolve(cfg.teacher))
    except checkpoint.CheckpointError as e:
        raise ValueError(f"teacher={cfg.teacher!r}: {e}") from e
    differ = network_differences(theirs, cfg, "this run")
    if differ:
        raise ValueError(f"teacher={cfg.teacher!r} cannot teach this run: its " + ", ".join(differ))


def _teacher_params(cfg: TrainConfig, env: Env, like: Any) -> tuple[Any, Any, int]:
    """The best parameters of ``cfg.teacher`` (passed by :func:`check_teacher`), laid out
    (replicated) like ``like``: ``(teaching, own, networks)``. Of an ensemble, the folder's
    own network (member 0) initialises the learner (``own``), and it alone teaches unless
    ``cfg.teacher_ensemble``; then ``teaching`` is every network, stacked on a leading axis
    of ``networks``.

    Raises:
        CheckpointError: no best checkpoint in the teacher's run, or a member that does not load.
        ValueError: an environment the teacher does not fit.
    """
    teacher = load_policy(cfg.teacher, env=env, ensemble=cfg.teacher_ensemble)

    # Built piece by piece from host copies, so that the same call serves a mesh that spans
    # several processes (each holds the same teacher). The learner is replicated, so its
    # sharding also lays out the stacked networks.
    def place(params: Any) -> Any:
        return jax.tree.map(
            lambda t, x: jax.make_array_from_callback(t.shape, x.sharding, t.__getitem__),
            jax.tree.map(np.asarray, params),
            like,
        )

    teaching = place(teacher.params)
    if teacher.networks == 1:
        return teaching, teaching, 1
    return teaching, place(jax.tree.map(lambda t: t[0], teacher.params)), teacher.networks


def _scalar(v: Any) -> Any:
    a = np.asarray(v)
    return float(a) if a.ndim == 0 else a.tolist()


def _resumable(state: TrainState) -> dict[str, Any]:
    return {
        "learner": state.learner,
        "key": state.key,
        "transitions": state.transitions,
        "episodes": state.episodes,
    }


def _save_interrupted(
    ckpt: checkpoint.StageCheckpoints,
    state: TrainState,
    saved: int,
    evals: int,
    best_score: float | None,
    wall_s: float,
) -> None:
    """Save ``latest`` from the last completed chunk if it is newer than the one on disk.

    A chunk interrupted while being dispatched has donated (deleted) its input state, which
    is then the chunk already saved; non-finite parameters are never saved.
    """
    leaves = jax.tree.leaves(_resumable(state))
    if any(x.is_deleted() for x in leaves if isinstance(x, jax.Array)):
        return
    transitions = int(distributed.to_host(state.transitions))
    if transitions > saved and _all_finite(state.learner.params):
        episodes = int(distributed.to_host(state.episodes))
        meta = {"transitions": transitions, "episodes": episodes, "wall_s": wall_s}
        ckpt.save_latest(
            transitions, _resumable(state), {"evals": evals, "best_score": best_score, **meta}
        )


class Interrupts:
    """Within ``with``: SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the main thread, but
    not while a checkpoint is written (:meth:`deferred`); the previous handlers come back on
    exit. A second signal during a save interrupts at once. Outside the main thread, or for
    a signal the process ignores, nothing is installed."""

    def __init__(self) -> None:
        self._depth = 0
        self._pending = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: object) -> None:
        if self._depth and not self._pending:
            self._pending = True
            return
        raise KeyboardInterrupt(signal.Signals(signum).name)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Hold back an interrupt until the block is done (then raise it)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if self._depth == 0 and self._pending:
            self._pending = False
            raise KeyboardInterrupt("interrupted during a checkpoint save")


def _resume(
    ckpt: checkpoint.StageCheckpoints, state: TrainState
) -> tuple[TrainState, int, float | None, float]:
    """``state`` continued from the stage's ``latest`` checkpoint, if it has one.

    Returns:
        The state, the evaluations done, the best score so far (``None``: none yet) and the
        stage's training seconds before this process (0 for checkpoints that predate it).
    """
    restored = ckpt.restore_latest(_resumable(state))
    if restored is None:
        return state, 0, None, 0.0
    saved, meta = restored
    state = state.replace(
        learner=saved["learner"],
        key=saved["key"],
        transitions=saved["transitions"],
        episodes=saved["episodes"],
    )
    return state, int(meta["evals"]), meta["best_score"], float(meta.get("wall_s", 0.0))


@jax.jit
def _finite(tree: Any) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def _all_finite(tree: Any) -> bool:
    """Whether every value of a (replicated) tree of float arrays is finite."""
    return bool(distributed.to_host(_finite(tree)))


class NonFiniteError(RuntimeError):
    """Training produced a non-finite loss or parameters; the checkpoints were left as they were."""


def _check_finite(m: dict[str, Any], state: TrainState, ckpt: checkpoint.StageCheckpoints) -> None:
    bad = [k for k in ("loss", "q_mean", "grad_norm") if k in m and not np.isfinite(m[k])]
    if not _all_finite(state.learner.params.online):
        bad.append("parameters")
    if bad:
        raise NonFiniteError(
            f"non-finite {', '.join(bad)} at {int(distributed.to_host(state.transitions))} "
            "transitions; stopped. "
            f"The last good checkpoints in {ckpt.path} are untouched. Try a lower "
            "dqn.learning_rate or dqn.max_grad_norm > 0."
        )
