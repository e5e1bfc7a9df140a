"""Training throughput: the jitted training loop against a host-side DQN loop, in one run.

For each environment count, the ``gpu`` preset's training chunk (``--task front``) is
compiled and timed once the buffer is past ``learning_starts``:

* environment steps and gradient updates per second of the full loop;
* environment-only throughput at the same count (``BipedEnv.step`` plus auto-reset with
  random actions, :func:`bipedrl.bench.bench_mjx`), and the learner's overhead
  ``1 - train / env_only``;
* compile time of the chunk, peak device memory, the replay buffer's bytes per transition,
  and the bytes of a buffer of 1M transitions at the ``gpu`` preset's 16,384 robots.

The baseline is the conventional loop of CleanRL's ``dqn_jax.py``: one environment stepped on
the CPU (the Gymnasium wrapper, JAX pinned to the CPU), a NumPy replay buffer on the host,
and a jitted update on the default device every ``--host-train-every`` steps, each fed a
minibatch copied from the host.

    python benchmarks/train_throughput.py --out bench_train.json       # GPU sweep
    python benchmarks/train_throughput.py --quick                      # CPU smoke test (CI)
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence

import jax
import numpy as np

from bipedrl import config, distributed, dqn, replay, training
from bipedrl.bench import bench_mjx, machine, write_json
from bipedrl.gym import BipedGymEnv


def _peak_bytes() -> int | None:
    stats = jax.local_devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def train_config(
    robot: str,
    num_envs: int,
    quick: bool,
    chunk_steps: int | None = None,
    observation: str = "binary",
    compact_obs: bool = False,
) -> config.TrainConfig:
    """The ``gpu`` preset reduced to ``front`` at ``num_envs`` (tiny with ``quick``).

    ``chunk_steps`` (default: the preset's) sets the control steps per jitted chunk and
    ``observation`` the ``env.observation`` (``binary`` or ``rich``), ``compact_obs`` the
    ``replay.compact_obs``. The
    evaluation interval grows to one chunk where the preset's is shorter, since evaluations
    happen between chunks (the benchmark times chunks only).
    """
    cfg = config.single_task(config.preset("gpu"), "front")
    steps = chunk_steps or cfg.loop.chunk_steps
    every = max(cfg.loop.eval_every, num_envs * steps)
    sets = [
        f"env.robot={robot}",
        f"env.observation={observation}",
        f"replay.compact_obs={str(compact_obs).lower()}",
        f"loop.num_envs={num_envs}",
        f"loop.chunk_steps={steps}",
        f"loop.eval_every={every}",
    ]
    if quick:
        sets += [
            "dqn.batch_size=64",
            "dqn.random_steps=64",
            "loop.chunk_steps=8",
            "replay.capacity=4096",
            "loop.eval_every=4096",
        ]
    return config.with_overrides(cfg, sets)


def bench_train(
    robot: str,
    num_envs: int,
    chunks: int,
    quick: bool,
    chunk_steps: int | None = None,
    observation: str = "binary",
    compact_obs: bool = False,
) -> dict:
    """Compile and time the training chunk at ``num_envs`` environments."""
    cfg = train_config(robot, num_envs, quick, chunk_steps, observation, compact_obs)
    stage = cfg.stage_plan()[0]
    env = training.stage_env(cfg, stage)
    mesh = distributed.make_mesh()
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, stage, False, mesh)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(0), mesh)
    teacher = np.zeros((), np.float32)
    t = time.perf_counter()
    compiled = chunk.run.lower(state, teacher).compile()
    compile_s = time.perf_counter() - t
    starts = training.learning_starts(cfg)
    warm = 0
    while int(state.transitions) < starts + cfg.loop.chunk_transitions():
        state, m = compiled(state, teacher)
        warm += 1
    jax.block_until_ready(state)
    t = time.perf_counter()
    for _ in range(chunks):
        state, m = compiled(state, teacher)
    jax.block_until_ready(state)
    seconds = time.perf_counter() - t
    assert float(m["updated"]) == cfg.loop.chunk_steps, "timed chunks must all be learning"
    steps = chunks * cfg.loop.chunk_transitions()
    updates = chunks * cfg.loop.chunk_steps * cfg.dqn.updates_per_step
    # The training state holding the paper's 1M transitions at the gpu preset's robot count,
    # from its shapes alone (nothing allocated).
    robots = config.preset("gpu").loop.num_envs
    million = config.with_overrides(
        cfg,
        [
            "replay.capacity=1000000",
            f"loop.num_envs={robots}",
            f"loop.eval_every={max(cfg.loop.eval_every, robots * cfg.loop.chunk_steps)}",
        ],
    )
    key = jax.random.PRNGKey(0)
    shapes = jax.eval_shape(lambda: training.init_state(env, learner, million, key, mesh))
    return {
        "robot": robot,
        "observation": observation,
        "compact_obs": compact_obs,
        "num_envs": num_envs,
        "devices": mesh.size,
        "batch_size": cfg.dqn.batch_size,
        "updates_per_step": cfg.dqn.updates_per_step,
        "chunk_steps": cfg.loop.chunk_steps,
        "chunk_compile_s": compile_s,
        "warm_chunks": warm,
        "timed_chunks": chunks,
        "train_env_steps_per_s": steps / seconds,
        "updates_per_s": updates / seconds,
        "peak_device_bytes": _peak_bytes(),
        "replay_bytes_per_transition": replay.bytes_per_transition(state.buffer),
        "replay_capacity": cfg.replay.capacity,
        "replay_bytes_1m": replay.nbytes(shapes.buffer),
    }


def bench_host_dqn(
    robot: str, steps: int, batch_size: int, train_every: int, observation: str = "binary"
) -> dict:
    """CleanRL's pattern: a CPU environment, a host buffer, a jitted device update."""
    cfg = config.preset("gpu").dqn
    cpu = jax.devices("cpu")[0]
    with jax.default_device(cpu):
        env = BipedGymEnv(robot, "front", observation=observation)
        obs, _ = env.reset(seed=0)
    learner = dqn.make_learner(cfg, env.env.num_actions, env.env.motors)
    update = jax.jit(learner.update)
    greedy = jax.jit(learner.greedy)
    state = learner.init(jax.random.PRNGKey(0), np.zeros((1, obs.shape[0]), np.float32))
    size = max(steps, batch_size)
    buf_obs = np.zeros((size, obs.shape[0]), obs.dtype)
    buf_next = np.zeros_like(buf_obs)
    buf_act = np.zeros((size,), np.int32)
    buf_rew = np.zeros((size,), np.float32)
    buf_disc = np.zeros((size,), np.float32)
    rng = np.random.default_rng(0)
    updates = 0

    def one(i: int) -> None:
        nonlocal obs, state, updates
        if rng.random() < 0.1:
            a = int(rng.integers(env.env.num_actions))
        else:
            a = int(greedy(state.params.online, obs[None])[0])
        with jax.default_device(cpu):
            nxt, r, term, trunc, _ = env.step(a)
        j = i % size
        buf_obs[j], buf_act[j], buf_rew[j], buf_next[j] = obs, a, r, nxt
        buf_disc[j] = 0.0 if term else cfg.gamma
        obs = nxt
        if term or trunc:
            with jax.default_device(cpu):
                obs, _ = env.reset()
        if i >= batch_size and i % train_every == 0:
            idx = rng.integers(0, min(i, size), batch_size)
            batch = replay.Batch(
                obs=buf_obs[idx],
                action=buf_act[idx],
                reward=buf_rew[idx],
                discount=buf_disc[idx],
                next_obs=buf_next[idx],
            )
            state, _ = update(state, batch)
            updates += 1

    warm = batch_size + 2 * train_every
    for i in range(warm):  # compiles the step, greedy and update
        one(i)
    jax.block_until_ready(state)
    updates = 0
    t = time.perf_counter()
    for i in range(warm, warm + steps):
        one(i)
    jax.block_until_ready(state)
    seconds = time.perf_counter() - t
    return {
        "robot": robot,
        "observation": observation,
        "host_env_steps_per_s": steps / seconds,
        "host_updates_per_s": updates / seconds,
        "host_batch_size": batch_size,
        "host_train_every": train_every,
        "host_timed_steps": steps,
    }


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark, print a table and return the results."""
    if args.quick:
        args.envs, args.chunks, args.host_steps, args.actions = [4], 1, 20, 2
    rows, env_only, host = [], [], []
    for robot in args.robots:
        host.append(
            bench_host_dqn(robot, args.host_steps, 128, args.host_train_every, args.observation)
        )
        print(json.dumps(host[-1]), flush=True)
        for n in args.envs:
            try:
                rows.append(
                    bench_train(
                        robot,
                        n,
                        args.chunks,
                        args.quick,
                        args.chunk_steps,
                        args.observation,
                        args.compact_obs,
                    )
                )
                env_only.append(
                    bench_mjx(
                        robot,
                        n,
                        args.actions,
                        repeats=2,
                        observation=args.observation,
                        physics_only=False,
                    )
                )
            except Exception as e:  # out of device memory at the largest counts
                print(f"{robot} n={n}: {type(e).__name__}: {str(e)[:200]}")
                break
            rows[-1]["env_only_steps_per_s"] = env_only[-1]["env_control_steps_per_s"]
            rows[-1]["learner_overhead"] = 1.0 - (
                rows[-1]["train_env_steps_per_s"] / rows[-1]["env_only_steps_per_s"]
            )
            print(json.dumps(rows[-1]), flush=True)
            write_json(args.out, {**machine(), "train": rows, "host_dqn": host})  # so far
    result = {**machine(), "train": rows, "host_dqn": host}
    print(
        f"\n{'robot':8} {'envs':>7} {'train st/s':>12} {'upd/s':>9} {'env-only st/s':>14} "
        f"{'overhead':>9} {'x host':>9} {'jit s':>6} {'peak MB':>8} {'B/trans':>7} "
        f"{'1M MB':>6}"
    )
    for r in rows:
        h = next(x for x in host if x["robot"] == r["robot"])
        peak = r["peak_device_bytes"]
        print(
            f"{r['robot']:8} {r['num_envs']:>7} {r['train_env_steps_per_s']:>12,.0f} "
            f"{r['updates_per_s']:>9,.0f} {r['env_only_steps_per_s']:>14,.0f} "
            f"{r['learner_overhead']:>9.1%} "
            f"{r['train_env_steps_per_s'] / h['host_env_steps_per_s']:>9,.0f} "
            f"{r['chunk_compile_s']:>6.1f} {(peak or 0) / 2**20:>8,.0f} "
            f"{r['replay_bytes_per_transition']:>7.1f} {r['replay_bytes_1m'] / 1e6:>6.1f}"
        )
    for h in host:
        print(
            f"{h['robot']:8} host-side DQN loop: {h['host_env_steps_per_s']:,.0f} env steps/s, "
            f"{h['host_updates_per_s']:,.1f} updates/s"
        )
    write_json(args.out, result)
    return result


def main(argv: Sequence[str] | None = None) -> None:
    """Parse the options and run."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=["biped4", "biped6"])
    p.add_argument("--envs", nargs="+", type=int, default=[1024, 4096, 16384])
    p.add_argument("--chunks", type=int, default=2, help="timed chunks per env count")
    p.add_argument(
        "--chunk-steps", type=int, help="control steps per jitted chunk (default: the preset's)"
    )
    p.add_argument(
        "--observation",
        choices=["binary", "rich"],
        default="binary",
        help="env.observation of every loop timed (the paper's flags, or flags plus physics)",
    )
    p.add_argument(
        "--compact-obs",
        action="store_true",
        help="replay.compact_obs=true: int8 flags and float16 physics quantities in the buffer",
    )
    p.add_argument("--actions", type=int, default=50, help="actions per env-only timed run")
    p.add_argument("--host-steps", type=int, default=2000, help="timed host-loop env steps")
    p.add_argument("--host-train-every", type=int, default=10, help="CleanRL's default: 10")
    p.add_argument("--quick", action="store_true", help="tiny CPU smoke test (not a measurement)")
    p.add_argument("--out", help="write the results as JSON here")
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
