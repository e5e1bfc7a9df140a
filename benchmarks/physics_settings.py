"""Physics settings against speed and stability: substeps, solver and line-search iterations.

For each robot and each variant (a :class:`bipedrl.env_config.PhysicsOptions`), measured in
one run on one machine, from one compiled program per variant:

* the scripted forward gait (:func:`bipedrl.gaits.gait_actions`, the same open-loop period for
  every robot) for ``--gait-actions`` actions on ``--envs`` robots through the physics alone
  under MJX (``vmap``), from the environment's reset (each robot with its own reset noise on
  the motor targets), the targets moving as ``BipedEnv.step`` moves them;
* speed: control steps (0.1 s actions) per second of that rollout, best of ``--repeats``,
  compile time apart; with ``--random-speed`` (the default) also the physics alone under
  random targets, :func:`bipedrl.bench.bench_mjx` as ``bipedrl bench`` runs it (a second
  compile per variant);
* stability: the fraction of robots fallen (torso below ``fall_height``, tilted past
  ``fall_tilt_deg``, or faulty physics, as in the environment) and the fraction whose physics
  went non-finite or past ``MAX_QVEL`` (:func:`bipedrl.env.physics_fault`) before any fall;
* accuracy: the mean distance walked along +x up to the end or the fall, and two deviations
  from the reference variant (by default the finest: most substeps, then iterations, then
  line-search iterations): the difference of the mean distances, and the mean over robots of
  the distance between a robot's final ground position and the same robot's (same reset
  noise) under the reference. The gaits were tuned at the MJCF's settings, so a change of
  distance is the settings' effect on this open-loop motion, not a better or worse gait.

Variants are ``mjcf`` (the MJCF's own ``<option>``: 5 substeps of 0.02 s, 4 iterations, 6
line-search iterations, sphere soles, torso contacts) or comma-separated ``PhysicsOptions``
fields, e.g. ``substeps=10``, ``substeps=20,iterations=8``, ``soles=box`` or
``torso_contacts=0``; unset fields keep the MJCF's. The reference runs first (by default the
finest, then sphere soles, then torso contacts), and the JSON is rewritten after every
variant, so a run cut short by a timeout keeps what it measured.

    python benchmarks/physics_settings.py --out physics.json          # GPU: default variants
    python benchmarks/physics_settings.py --robots biped4 --variants mjcf substeps=10
    python benchmarks/physics_settings.py --quick                     # CPU smoke test (CI)
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedrl import gaits, reference, robots
from bipedrl._mjx import mjx
from bipedrl.bench import bench_mjx, machine, write_json
from bipedrl.env import BipedEnv, make_env
from bipedrl.env_config import PhysicsOptions, parse_physics

#: The variants measured by default, as ``--variants`` takes them.
DEFAULT_VARIANTS: tuple[str, ...] = (
    "mjcf",
    "substeps=2",
    "substeps=10",
    "substeps=20",
    "iterations=1",
    "iterations=2",
    "iterations=8",
    "ls_iterations=2",
    "ls_iterations=12",
    "substeps=20,iterations=8,ls_iterations=12",
)

#: The variants of ``--quick`` unless ``--variants`` is given: the MJCF's and a coarser one.
QUICK_VARIANTS: tuple[str, ...] = ("mjcf", "substeps=2,iterations=1,ls_iterations=2")


def resolved(robot: str, physics: PhysicsOptions) -> tuple[int, int, int]:
    """``(substeps, iterations, ls_iterations)`` that ``physics`` gives ``robot``."""
    spec = robots.load(robot, physics)
    return spec.substeps, int(spec.model.opt.iterations), int(spec.model.opt.ls_iterations)


def gait_physics(env: BipedEnv, n: int, steps: int, repeats: int, seed: int) -> dict:
    """The forward gait for ``steps`` actions on ``n`` robots, through the physics alone.

    The robots start from ``env.reset`` (one key each: reset noise on the motor targets); each
    action moves the targets as ``BipedEnv.step`` does (``clip(target + dirs * action_step)``)
    and runs ``spec.substeps`` ``mjx.step`` calls, batched with ``vmap``. A robot has fallen
    when, after an action, its torso is below ``fall_height``, tilted past ``fall_tilt_deg``
    or its physics is faulty (:func:`bipedrl.env.physics_fault`), as in the environment; its
    position is then frozen at the last action before the fall (or the fault).

    Args:
        env: the environment (its physics options are the variant's).
        n: robots.
        steps: actions, ``>= 1``.
        repeats: timed runs of the compiled rollout; the best is reported.
        seed: PRNG seed of the resets; the same seed gives every variant the same noise.

    Returns:
        ``compile_s`` (the rollout, reset apart), ``run_s`` (best run, seconds),
        ``control_steps_per_s`` (``n * steps / run_s``), and per robot: ``fallen`` ``(n,)``
        bool, ``nonfinite`` ``(n,)`` bool (a fault no later than the first fall), ``forward_m``
        ``(n,)`` the distance along +x from the reset position to the last position before the
        fall (or at the end), metres, and ``end_xy`` ``(n, 2)`` that position, metres.
    """
    spec = env.spec
    dirs = np.stack(
        [reference.decode(a, spec.motors) for a in gaits.gait_actions(spec.name, "forward", steps)]
    )
    delta = jnp.asarray(dirs * spec.params.action_step, jnp.float32)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), n))
    # The environment's own substeps and fall rule (its energy and unused measures are
    # dropped by XLA as dead code).
    simulate = jax.vmap(lambda d: env._simulate(d)[0])
    measure = jax.vmap(env._measure)

    def roll(data: mjx.Data, target: jax.Array, start: jax.Array):
        none = jnp.zeros((n,), bool)

        def one(carry, d):
            data, target, fell, fault, xy = carry
            target = jnp.clip(target + d, spec.ctrl_low, spec.ctrl_high)
            data = simulate(data.replace(ctrl=target.astype(data.ctrl.dtype)))
            m = measure(data)
            fall_now = m["fallen"]
            xy = jnp.where((fell | fall_now)[:, None], xy, m["xy"])
            fault = fault | (m["nonfinite"] & ~fell)
            return (data, target, fell | fall_now, fault, xy), None

        carry = (data, target, none, none, start)
        _, _, fell, fault, xy = jax.lax.scan(one, carry, delta)[0]
        return fell, fault, xy

    args = (state.pipeline_state, state.info["task"].target, state.info["torso_xy"])
    t = time.perf_counter()
    compiled = jax.jit(roll).lower(*args).compile()
    compile_s = time.perf_counter() - t
    fell, fault, xy = jax.block_until_ready(compiled(*args))  # warm-up run
    run_s = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        run_s = min(run_s, time.perf_counter() - t)
    xy = np.asarray(xy, np.float64)
    return {
        "compile_s": compile_s,
        "run_s": run_s,
        "control_steps_per_s": n * steps / run_s,
        "fallen": np.asarray(fell),
        "nonfinite": np.asarray(fault),
        "forward_m": xy[:, 0] - np.asarray(state.info["torso_xy"], np.float64)[:, 0],
        "end_xy": xy,
    }


def measure(
    robot: str, label: str, physics: PhysicsOptions, args: argparse.Namespace
) -> tuple[dict, dict]:
    """Speed and gait of one variant: (the JSON row without deviations, the raw rollout)."""
    env = make_env(robot, "front", physics=physics)
    gait = gait_physics(env, args.envs, args.gait_actions, args.repeats, args.seed)
    opt = env.spec.model.opt
    row = {
        "robot": robot,
        "variant": label,
        "substeps": env.spec.substeps,
        "timestep_s": float(opt.timestep),
        "iterations": int(opt.iterations),
        "ls_iterations": int(opt.ls_iterations),
        "solver": mujoco.mjtSolver(int(opt.solver)).name.removeprefix("mjSOL_").lower(),
        "soles": physics.soles,
        "torso_contacts": physics.torso_contacts,
        "num_envs": args.envs,
        "gait_actions": args.gait_actions,
        "gait_compile_s": gait["compile_s"],
        "gait_run_s": gait["run_s"],
        "gait_control_steps_per_s": gait["control_steps_per_s"],
        "gait_physics_steps_per_s": gait["control_steps_per_s"] * env.spec.substeps,
        "frac_fallen": float(gait["fallen"].mean()),
        "frac_nonfinite": float(gait["nonfinite"].mean()),
        "forward_m_mean": float(gait["forward_m"].mean()),
        "forward_m_std": float(gait["forward_m"].std()),
    }
    if args.random_speed:
        speed = bench_mjx(
            robot, args.envs, args.speed_actions, args.repeats, physics, full_env=False
        )
        row["random_compile_s"] = speed["physics_compile_s"]
        row["random_control_steps_per_s"] = speed["physics_control_steps_per_s"]
    return row, gait


def _print_row(r: dict) -> None:
    random = r.get("random_control_steps_per_s")
    print(
        f"{r['robot']:7} {r['variant']:42} {r['substeps']:>3} {r['timestep_s'] * 1000:>6.2f} "
        f"{r['iterations']:>3} {r['ls_iterations']:>3} "
        f"{r['gait_control_steps_per_s']:>12,.0f} {r['gait_compile_s']:>6.1f} "
        + (f"{random:>12,.0f} " if random is not None else f"{'-':>12} ")
        + f"{r['frac_fallen']:>6.1%} {r['frac_nonfinite']:>6.1%} "
        f"{r['forward_m_mean']:>7.3f} {r['forward_dev_m']:>+7.3f} {r['end_xy_dev_m_mean']:>7.3f}",
        flush=True,
    )


_HEADER = (
    f"{'robot':7} {'variant':42} {'sub':>3} {'dt ms':>6} {'it':>3} {'ls':>3} "
    f"{'gait ctrl/s':>12} {'jit s':>6} {'rand ctrl/s':>12} {'fallen':>6} {'nonfin':>6} "
    f"{'fwd m':>7} {'dfwd m':>7} {'dxy m':>7}"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    p.add_argument("--robots", nargs="+", default=list(robots.ROBOTS), choices=robots.ROBOTS)
    p.add_argument(
        "--variants",
        nargs="+",
        default=list(DEFAULT_VARIANTS),
        help="'mjcf' or FIELD=VALUE[,FIELD=VALUE...] with FIELD a PhysicsOptions field "
        "(substeps, iterations, ls_iterations, soles, torso_contacts, solver)",
    )
    p.add_argument(
        "--reference",
        help="the variant the deviations are measured from (added if missing; default: the "
        "finest of --variants by substeps, then iterations, then ls_iterations)",
    )
    p.add_argument("--envs", type=int, default=4096, help="robots stepped together")
    p.add_argument("--gait-actions", type=int, default=100, help="actions of the forward gait")
    p.add_argument("--repeats", type=int, default=3, help="timed runs (the best is reported)")
    p.add_argument(
        "--random-speed",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also time the physics under random targets, as `bipedrl bench` does (a second "
        "compile per variant)",
    )
    p.add_argument("--speed-actions", type=int, default=50, help="actions per random-target run")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the resets")
    p.add_argument("--quick", action="store_true", help="tiny CPU smoke test (not a measurement)")
    p.add_argument("--out", help="write the results as JSON here (rewritten after each variant)")


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark with parsed options, print a table and return the results."""
    if args.quick:
        args.envs, args.gait_actions, args.speed_actions, args.repeats = 4, 5, 2, 1
        if args.variants == list(DEFAULT_VARIANTS):
            args.variants = list(QUICK_VARIANTS)
    for name in ("envs", "gait_actions", "speed_actions", "repeats"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}={getattr(args, name)} must be >= 1")
    variants = {label: parse_physics(label) for label in args.variants}
    if args.reference is not None and args.reference not in variants:
        variants[args.reference] = parse_physics(args.reference)
    settings = ("envs", "gait_actions", "repeats", "random_speed", "speed_actions", "seed")
    result = {
        **machine(),
        "quick": bool(args.quick),
        "settings": {k: getattr(args, k) for k in settings},
        "references": {},
        "rows": [],
    }
    print(_HEADER, flush=True)
    for robot in args.robots:
        ref = args.reference or max(
            variants,
            key=lambda v: (
                *resolved(robot, variants[v]),
                variants[v].soles == "spheres",
                variants[v].torso_contacts,
            ),
        )
        result["references"][robot] = ref
        # The reference runs first, so every row can be compared with it as soon as it exists.
        order = [ref, *(v for v in variants if v != ref)]
        ref_gait = None
        for label in order:
            row, gait = measure(robot, label, variants[label], args)
            if ref_gait is None:
                ref_gait, ref_row = gait, row
            row["forward_dev_m"] = row["forward_m_mean"] - ref_row["forward_m_mean"]
            row["end_xy_dev_m_mean"] = float(
                np.linalg.norm(gait["end_xy"] - ref_gait["end_xy"], axis=1).mean()
            )
            row["is_reference"] = label == ref
            result["rows"].append(row)
            _print_row(row)
            write_json(args.out, result)
    return result


def main(argv: Sequence[str] | None = None) -> dict:
    """Entry point: parse ``argv``, run, and return the results."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    for text in [*args.variants, *([args.reference] if args.reference else [])]:
        try:
            parse_physics(text)
        except ValueError as e:
            p.error(f"--variants/--reference: {e}")
    return run(args)


if __name__ == "__main__":
    main()
