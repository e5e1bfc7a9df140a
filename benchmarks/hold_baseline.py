"""The do-nothing baseline: every motor holds its standing target for the whole episode.

Evaluated with the trainer's own evaluator (``bipedrl.evaluate``), so its figures sit beside
``bipedrl eval --json`` of a trained policy. With no pushes it shows that standing still is
stable; a sweep of ``--push-speeds`` shows how hard a push the held pose survives.

    python benchmarks/hold_baseline.py --robots biped4 biped6 --task balance \
        --push-speeds 0 0.3 0.4 0.5 --episodes 100 --out hold.json
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys

import jax
import jax.numpy as jnp

import bipedrl
from bipedrl import actions, evaluate
from bipedrl.bench import write_json


def hold_q_values(motors: int) -> evaluate.QFunction:
    """A Q-function whose greedy action is always "hold every motor" (a one-hot Q)."""
    n = 3**motors
    one_hot = jax.nn.one_hot(actions.encode([0] * motors), n)

    def q_values(params: object, obs: jax.Array) -> jax.Array:
        return jnp.broadcast_to(one_hot, (obs.shape[0], n))

    return q_values


def measure(robot: str, task: str, episodes: int, seed: int, **env_overrides: float) -> dict:
    """``bipedrl eval``'s figures of the hold policy; ``episodes`` per goal."""
    env = bipedrl.make_env(robot, task, **env_overrides)
    ev = jax.jit(evaluate.make_evaluator(env, hold_q_values(env.motors), episodes))
    m = jax.device_get(ev(None, jax.random.PRNGKey(seed)))
    out = {k: v.tolist() for k, v in m.items()}
    return {"robot": robot, "task": task, **env_overrides, **out}


def main(argv: list[str] | None = None) -> list[dict]:
    """Measure every robot x push speed; print a table, optionally write JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=list(bipedrl.ROBOTS), choices=bipedrl.ROBOTS)
    p.add_argument("--task", default="balance", choices=bipedrl.TASKS)
    p.add_argument("--push-speeds", nargs="+", type=float, default=[0.0], metavar="M_PER_S")
    p.add_argument("--push-interval", type=int, default=50, help="actions between pushes")
    p.add_argument("--episodes", type=int, default=100, help="episodes per goal")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the rows as JSON here")
    args = p.parse_args(argv)
    rows = [
        measure(
            robot,
            args.task,
            args.episodes,
            args.seed,
            push_speed=speed,
            push_interval=args.push_interval,
        )
        for robot in args.robots
        for speed in args.push_speeds
    ]
    print("| robot | task | push (m/s every N actions) | success | falls | timeouts | score |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        push = f"{r['push_speed']:g} / {r['push_interval']}" if r["push_speed"] else "none"
        print(
            f"| {r['robot']} | {r['task']} | {push} | {100 * r['success_rate']:.0f} % "
            f"| {100 * r['fall_rate']:.0f} % | {100 * r['timeout_rate']:.0f} % "
            f"| {r['score']:.2f} |"
        )
    if args.out:
        meta = {
            "device": str(jax.devices()[0].device_kind),
            "host": platform.processor() or platform.machine(),
            "date": datetime.date.today().isoformat(),
            "command": "python benchmarks/hold_baseline.py "
            + " ".join(sys.argv[1:] if argv is None else argv),
        }
        write_json(args.out, {**meta, "rows": rows})
    return rows


if __name__ == "__main__":
    main()
