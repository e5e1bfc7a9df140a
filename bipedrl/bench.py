"""Environment throughput: MJX (physics alone and the full environment step) against the CPU
baselines a user would otherwise pick, measured in the same run on the same machine.

Measures, for each robot:
* ``mjx_physics``: ``substeps`` x ``mjx.step`` per action, batched with ``vmap``;
* ``mjx_env``: ``BipedEnv.step`` (physics, encoding, reward) plus the auto-reset, as the trainer
  runs it;
* ``c_single``: MuJoCo's C engine, one thread, ``mj_step`` with the same substeps;
* ``c_rollout``: ``mujoco.rollout`` over all CPU cores.
Control steps are 0.1 s actions; physics steps are ``mj_step`` calls. JIT time is reported
apart from run time.

    bipedrl bench --out bench_env.json           # GPU: full sweep
    bipedrl bench --quick                        # CPU smoke test (CI)

``benchmarks/env_throughput.py`` is the same program as a script.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

from bipedrl import robots
from bipedrl._mjx import mjx
from bipedrl.batching import cpu_limit, vmap_envs
from bipedrl.env import make_env
from bipedrl.env_config import PhysicsOptions, parse_physics


def machine() -> dict:
    """What a benchmark ran on: device, device count, host CPU, date, versions.

    ``device_bytes_limit`` is what JAX's allocator may hand out on the first device (bytes;
    on a GPU 75 % of its memory unless ``XLA_PYTHON_CLIENT_MEM_FRACTION`` says otherwise),
    ``None`` where the backend does not report it (the CPU).
    """
    d = jax.devices()[0]
    stats = d.memory_stats() or {}
    return {
        "device": f"{d.platform}:{getattr(d, 'device_kind', '')}",
        "device_bytes_limit": stats.get("bytes_limit"),
        "devices": jax.device_count(),
        "host": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d"),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
    }


def write_json(path: str | None, result: dict) -> None:
    """Write a benchmark's results as JSON where a path is given."""
    if path:
        with open(path, "w") as f:
            json.dump(result, f, indent=1)


def _device_bytes(compiled) -> int:
    """Device memory a compiled function holds while it runs: arguments, outputs and XLA's
    temporaries, less the outputs that reuse an argument's buffer (bytes, from XLA's own
    buffer assignment, so known before the first run)."""
    m = compiled.memory_analysis()
    return int(
        m.argument_size_in_bytes
        + m.output_size_in_bytes
        + m.temp_size_in_bytes
        - m.alias_size_in_bytes
    )


def _timed(fn, *args, repeats: int):
    """(compile seconds, best run seconds, device bytes) of a jitted function."""
    t = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t
    device_bytes = _device_bytes(compiled)
    out = compiled(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        out = compiled(*args)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t)
    return compile_s, best, device_bytes


def bench_mjx(
    robot: str,
    n: int,
    actions: int,
    repeats: int,
    physics: PhysicsOptions | None = None,
    full_env: bool = True,
    observation: str = "binary",
    physics_only: bool = True,
) -> dict:
    """Physics-only and full-environment control steps per second at ``n`` environments.

    Args:
        robot: one of :data:`bipedrl.ROBOTS`.
        n: environments stepped together (``vmap``).
        actions: 0.1 s actions per timed run.
        repeats: timed runs; the best is reported.
        physics: substeps and solver iterations (:class:`PhysicsOptions`); ``None`` keeps
            the MJCF's.
        full_env: time ``BipedEnv.step`` with the auto-reset (a compile of its own).
        observation: ``EnvConfig.observation`` of the full environment, ``binary`` or ``rich``.
        physics_only: time ``mjx.step`` under random targets (a compile of its own).

    Returns:
        A row: ``robot``, ``num_envs``, ``substeps``, ``timestep_s``, ``iterations``,
        ``ls_iterations``, ``state_bytes_per_env`` (one environment's ``State``); with
        ``physics_only``, ``physics_compile_s``, ``physics_control_steps_per_s``,
        ``physics_steps_per_s`` and ``physics_device_bytes``; with ``full_env``,
        ``env_compile_s``, ``env_control_steps_per_s`` and ``env_device_bytes`` (what the
        timed function holds on the device while it runs, from XLA's buffer assignment).

    Raises:
        ValueError: neither ``physics_only`` nor ``full_env``.
    """
    if not (physics_only or full_env):
        raise ValueError("bench_mjx: physics_only and full_env are both off; nothing to time")
    env = make_env(robot, "front", physics=physics or PhysicsOptions(), observation=observation)
    spec = env.spec
    limit = cpu_limit(env)
    mx = mjx.put_model(spec.model)
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    state = jax.jit(vmap_envs(env.reset, limit))(keys)

    @jax.jit
    def step_physics(data, key):
        def one_action(d, k):
            ctrl = jax.random.uniform(
                k, (n, spec.motors), minval=spec.ctrl_low, maxval=spec.ctrl_high
            )
            d = d.replace(ctrl=ctrl)
            d = jax.lax.scan(
                lambda x, _: (vmap_envs(lambda one: mjx.step(mx, one), limit)(x), None),
                d,
                None,
                length=spec.substeps,
            )[0]
            return d, None

        return jax.lax.scan(one_action, data, jax.random.split(key, actions))[0]

    @jax.jit
    def full(s, key):
        def one(s, k):
            k_a, k_r = jax.random.split(k)
            a = jax.random.randint(k_a, (n,), 0, env.num_actions)
            nxt = vmap_envs(env.step, limit)(s, a)
            fresh = vmap_envs(env.reset, limit)(jax.random.split(k_r, n))
            done = nxt.done > 0
            pick = lambda x, y: jnp.where(done.reshape((-1,) + (1,) * (x.ndim - 1)), x, y)  # noqa: E731
            return jax.tree.map(pick, fresh, nxt), None

        return jax.lax.scan(one, s, jax.random.split(key, actions))[0]

    key = jax.random.PRNGKey(1)
    opt = spec.model.opt
    row = {
        "robot": robot,
        "num_envs": n,
        "substeps": spec.substeps,
        "timestep_s": float(opt.timestep),
        "iterations": int(opt.iterations),
        "ls_iterations": int(opt.ls_iterations),
        "state_bytes_per_env": sum(x.nbytes for x in jax.tree.leaves(state)) // n,
    }
    if physics_only:
        c_phys, t_phys, b_phys = _timed(step_physics, state.pipeline_state, key, repeats=repeats)
        row["physics_compile_s"] = c_phys
        row["physics_control_steps_per_s"] = n * actions / t_phys
        row["physics_steps_per_s"] = n * actions * spec.substeps / t_phys
        row["physics_device_bytes"] = b_phys
    if full_env:
        c_full, t_full, b_full = _timed(full, state, key, repeats=repeats)
        row["env_compile_s"] = c_full
        row["env_control_steps_per_s"] = n * actions / t_full
        row["env_device_bytes"] = b_full
    return row


def _rates(run: Callable[[], object], steps: int, repeats: int) -> list[float]:
    """``steps`` per second of each of ``repeats`` timed calls of ``run``."""
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        rates.append(steps / (time.perf_counter() - t))
    return rates


def bench_c(
    robot: str,
    actions: int,
    rollouts: int,
    physics: PhysicsOptions | None = None,
    repeats: int = 1,
) -> dict:
    """MuJoCo's C engine: one thread, and ``mujoco.rollout`` over every core.

    Each is timed ``repeats`` times and the best run is reported, as for MJX; every run's
    rate is kept (``c_single_runs``, ``c_rollout_runs``: control steps per second) so the
    baseline's spread is in the result. ``physics`` (default: the MJCF's) gives the C engine
    the same model as the MJX rows.
    """
    spec = robots.load(robot, physics)
    m = spec.model
    rng = np.random.default_rng(0)
    targets = rng.uniform(spec.ctrl_low, spec.ctrl_high, size=(actions, spec.motors))
    d = mujoco.MjData(m)

    def single() -> None:
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        for a in range(actions):
            d.ctrl[:] = targets[a]
            for _ in range(spec.substeps):
                mujoco.mj_step(m, d)

    single_runs = _rates(single, actions, repeats)

    threads = os.cpu_count() or 1
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.empty(size)
    mujoco.mj_getState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.tile(state0, (rollouts, 1))
    ctrl = np.repeat(
        rng.uniform(spec.ctrl_low, spec.ctrl_high, size=(rollouts, actions, spec.motors)),
        spec.substeps,
        axis=1,
    )
    datas = [mujoco.MjData(m) for _ in range(threads)]
    rollout.rollout(m, datas, init, ctrl[:, :10])  # warm the thread pool
    rollout_runs = _rates(
        lambda: rollout.rollout(m, datas, init, ctrl), rollouts * actions, repeats
    )
    return {
        "robot": robot,
        "c_single_control_steps_per_s": max(single_runs),
        "c_rollout_control_steps_per_s": max(rollout_runs),
        "c_rollout_threads": threads,
        "c_rollout_batch": rollouts,
        "c_single_runs": single_runs,
        "c_rollout_runs": rollout_runs,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The benchmark's options (shared by ``bipedrl bench`` and the script)."""
    p.add_argument("--robots", nargs="+", default=list(robots.ROBOTS), choices=robots.ROBOTS)
    p.add_argument("--envs", nargs="+", type=int, default=[256, 1024, 4096, 8192, 16384, 32768])
    p.add_argument("--actions", type=int, default=50, help="actions per timed run")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument(
        "--physics",
        default="mjcf",
        help="physics settings of MJX and the C baselines alike, as FIELD=VALUE[,...] of "
        "env.physics (e.g. ls_iterations=2,torso_contacts=0); default mjcf: the MJCF's",
    )
    p.add_argument("--quick", action="store_true", help="tiny CPU smoke test (not a measurement)")
    p.add_argument("--out", help="write the results as JSON here")


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark with parsed options, print a table and return the results."""
    if args.quick:
        args.envs, args.actions, args.repeats = [4], 2, 1
    physics = parse_physics(args.physics)
    rows, base, failed = [], [], []
    # Rewritten after every measurement, so a run cut short keeps what it measured.
    result = {
        **machine(),
        "physics": dataclasses.asdict(physics),
        "mjx": rows,
        "c": base,
        "failed": failed,
    }
    for robot in args.robots:
        base.append(
            bench_c(
                robot,
                actions=20 if args.quick else 500,
                rollouts=4 if args.quick else 4 * (os.cpu_count() or 1),
                physics=physics,
                repeats=args.repeats,
            )
        )
        print(json.dumps(base[-1]), flush=True)
        write_json(args.out, result)
        for n in args.envs:
            try:
                rows.append(bench_mjx(robot, n, args.actions, args.repeats, physics))
            except Exception as e:  # out of device memory past the largest count that fits
                failed.append(
                    {"robot": robot, "num_envs": n, "error": f"{type(e).__name__}: {e}"[:500]}
                )
                print(f"{robot} n={n}: {failed[-1]['error'][:200]}", flush=True)
                write_json(args.out, result)
                break
            print(json.dumps(rows[-1]), flush=True)
            write_json(args.out, result)
    print(
        f"\n{'robot':8} {'envs':>7} {'env ctrl/s':>12} {'phys ctrl/s':>12} {'x rollout':>10} "
        f"{'env jit s':>9}"
    )
    for r in rows:
        c = next(b for b in base if b["robot"] == r["robot"])
        ratio = r["env_control_steps_per_s"] / c["c_rollout_control_steps_per_s"]
        print(
            f"{r['robot']:8} {r['num_envs']:>7} {r['env_control_steps_per_s']:>12,.0f} "
            f"{r['physics_control_steps_per_s']:>12,.0f} {ratio:>10.2f} "
            f"{r['env_compile_s']:>9.1f} {r['env_device_bytes'] / 1e6:>8,.0f}"
        )
    for f in failed:
        print(f"{f['robot']:8} {f['num_envs']:>7} did not run: {f['error'][:120]}")
    for c in base:
        print(
            f"{c['robot']:8} C single thread {c['c_single_control_steps_per_s']:,.0f} ctrl/s; "
            f"rollout x{c['c_rollout_threads']} {c['c_rollout_control_steps_per_s']:,.0f} ctrl/s"
        )
    return result


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of ``benchmarks/env_throughput.py``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        parse_physics(args.physics)
    except ValueError as e:
        p.error(f"--physics: {e}")
    run(args)


if __name__ == "__main__":
    main()
