"""Where a policy's falls start: its episodes traced action by action on one goal.

Runs the same episodes as ``bipedrl eval POLICY --goals GOAL --episodes N --seed S`` (the
evaluator's keys and resets), acting by the policy's own mirror and stand rules, and records
each action's torso tilt, yaw and distance from the goal. For the episodes that fell it
reports how far from the goal they fell; when the torso first left the goal's disc
(``env.reach_radius``; on a walk, after reaching it) against when the fall was declared,
and how far the torso was tilted then and three actions earlier; and how far the robot had
turned. Of the falls after the robot stood on its goal (``bipedrl eval``'s
``fall_after_goal_rate``), it counts those in which the policy never took the hold action
(:func:`bipedrl.actions.hold`) between first standing there and the fall: under the stand
rule ``hold`` these stood on the goal only with a sole in the air, where the network acts
(docs/results.md, "Where the stand's falls come"). For the successes: how far they tilted
and strayed at most. That tells a tip that carries the torso out of the disc from a
walk-off that changes what the angle flag measures (docs/results.md, "biped6 `turn`'s half
turn").

    python benchmarks/fall_trace.py biped6/turn --goal 0,0,180 --episodes 300 --seed 1 \
        --out trace.json
    python benchmarks/fall_trace.py biped6/front_back --goal=-0.5,0,0    # "=" before a "-"
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bipedrl import actions, policy
from bipedrl.batching import cpu_limit, vmap_envs
from bipedrl.bench import write_json
from bipedrl.cli import parse_goals
from bipedrl.env import BipedEnv

#: Edges of the histogram of how far the robot had turned when it fell, degrees.
TURN_EDGES = (0, 30, 60, 90, 120, 150, 180, 360)
#: Actions before leaving the disc at which the earlier tilt is read.
LOOKBACK = 3


def make_env(pol: policy.Policy, goal: str) -> BipedEnv:
    """The policy's environment with its goals replaced by ``goal`` (``"x,y,heading"``)."""
    return BipedEnv(dataclasses.replace(pol.config.env, goals=parse_goals(goal)))


def trace(
    pol: policy.Policy, env: BipedEnv, episodes: int, key: jax.Array
) -> dict[str, np.ndarray]:
    """Roll ``episodes`` episodes of goal 0 until each has ended, for at most
    ``T = env.episode_length`` actions (as the evaluator does).

    Returns arrays of shape ``(T, N)``: ``live`` (the episode had not ended before this
    action; false in every row after the last episode ended, whose other entries are zero),
    ``fall`` and ``success`` (this action ended it so), ``on_goal`` (after it the robot stood
    stable on the goal), ``held`` (it was the hold action), ``dist_m`` (torso to goal),
    ``tilt_deg`` (torso from upright) and ``yaw_deg`` (unwrapped along each episode).
    """
    q = pol.q_function()
    limit = cpu_limit(env)
    step = vmap_envs(env.step, limit)
    reset = vmap_envs(env.reset_with_goal, limit)
    torso = env.spec.torso_id
    hold = actions.hold(pol.motors)

    horizon = env.episode_length
    dtypes = {k: bool for k in ("live", "fall", "success", "on_goal", "held")}
    names = (*dtypes, "dist_m", "tilt_deg", "yaw_rad")

    def run(params: Any, key: jax.Array) -> dict[str, jax.Array]:
        state = reset(jax.random.split(key, episodes), jnp.zeros((episodes,), jnp.int32))
        rows = {k: jnp.zeros((horizon, episodes), dtypes.get(k, jnp.float32)) for k in names}

        def body(c: tuple) -> tuple:
            t, s, live, rows = c
            a = jnp.argmax(q(params, s.obs), axis=-1).astype(jnp.int32)
            nxt = step(s, a)
            rot = nxt.pipeline_state.xmat[:, torso]
            rec = {
                "live": live,
                "fall": nxt.metrics["fall"] > 0,
                "success": nxt.metrics["success"] > 0,
                "on_goal": nxt.metrics["on_goal"] > 0,
                "held": a == hold,
                "dist_m": nxt.metrics["dist_m"],
                "tilt_deg": jnp.degrees(jnp.arccos(jnp.clip(rot[:, 2, 2], -1.0, 1.0))),
                "yaw_rad": jnp.arctan2(rot[:, 1, 0], rot[:, 0, 0]),
            }
            rows = {k: rows[k].at[t].set(rec[k]) for k in names}
            return t + 1, nxt, live & (nxt.done <= 0), rows

        def cond(c: tuple) -> jax.Array:
            return (c[0] < horizon) & jnp.any(c[2])

        init = (jnp.int32(0), state, jnp.ones((episodes,), bool), rows)
        return jax.lax.while_loop(cond, body, init)[3]

    out = jax.device_get(jax.jit(run)(pol.params, key))
    out = {k: np.asarray(v) for k, v in out.items()}
    out["yaw_deg"] = np.degrees(np.unwrap(out.pop("yaw_rad"), axis=0))
    return out


def _pctl(values: list[float], qs: tuple[int, ...]) -> list[float] | None:
    return [round(float(v), 3) for v in np.percentile(values, qs)] if values else None


def summarise(tr: dict[str, np.ndarray], reach_radius: float) -> dict[str, Any]:
    """Figures of a :func:`trace`: rates, and where the falls started (see the module doc)."""
    live = tr["live"]
    ended_fall = tr["fall"] & live
    ended_win = tr["success"] & live
    fell = np.flatnonzero(ended_fall.any(0))
    won = np.flatnonzero(ended_win.any(0))
    n = live.shape[1]
    fall_step, leave_step, tilt_leave, tilt_before, turned, fall_dist = [], [], [], [], [], []
    goal_to_fall, never_held = [], 0
    for i in fell:
        t = int(np.argmax(ended_fall[:, i]))
        fall_step.append(t)
        stood = np.flatnonzero(tr["on_goal"][: t + 1, i])
        if stood.size:
            goal_to_fall.append(t - int(stood[0]))
            never_held += not tr["held"][stood[0] + 1 : t + 1, i].any()
        fall_dist.append(tr["dist_m"][t, i])
        turned.append(abs(tr["yaw_deg"][t, i] - tr["yaw_deg"][0, i]))
        inside = tr["dist_m"][: t + 1, i] <= reach_radius
        out = np.flatnonzero(inside[:-1] & ~inside[1:]) + 1  # in the disc, then out of it
        if out.size:
            b = int(out[0])
            leave_step.append(t - b)
            tilt_leave.append(tr["tilt_deg"][b, i])
            tilt_before.append(tr["tilt_deg"][max(b - LOOKBACK, 0), i])
    win_step = [int(np.argmax(ended_win[:, i])) + 1 for i in won]
    max_tilt = [tr["tilt_deg"][live[:, i], i].max() for i in won]
    max_dist = [tr["dist_m"][live[:, i], i].max() for i in won]
    counts = np.histogram(turned, bins=TURN_EDGES)[0] if turned else np.zeros(len(TURN_EDGES) - 1)
    return {
        "episodes": n,
        "success_rate": len(won) / n,
        "fall_rate": len(fell) / n,
        "falls": {
            "count": len(fell),
            "mean_actions_to_fall": float(np.mean(fall_step)) + 1 if fall_step else None,
            "dist_to_goal_at_fall_m_p10_p50_p90": _pctl(fall_dist, (10, 50, 90)),
            "left_disc_fraction": len(leave_step) / len(fell) if len(fell) else None,
            "actions_from_leaving_to_fall_median": (
                float(np.median(leave_step)) if leave_step else None
            ),
            "tilt_on_leaving_deg_p10_p50_p90": _pctl(tilt_leave, (10, 50, 90)),
            f"tilt_{LOOKBACK}_actions_before_leaving_deg_p10_p50_p90": _pctl(
                tilt_before, (10, 50, 90)
            ),
            "after_goal_count": len(goal_to_fall),
            "after_goal_never_held_count": never_held,
            "actions_from_goal_to_fall_median": (
                float(np.median(goal_to_fall)) if goal_to_fall else None
            ),
            "turned_at_fall_deg_edges": list(TURN_EDGES),
            "turned_at_fall_counts": [int(c) for c in counts],
        },
        "successes": {
            "count": len(won),
            "mean_actions_to_goal": float(np.mean(win_step)) if win_step else None,
            "max_tilt_deg_p50_p90_p99": _pctl(max_tilt, (50, 90, 99)),
            "max_dist_m_p50_p90_p99": _pctl(max_dist, (50, 90, 99)),
        },
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="a shipped policy's name or a run directory")
    p.add_argument("--goal", required=True, help='one goal, "x,y,heading" (metres, degrees)')
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", help="write the figures as JSON here")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes={args.episodes} must be >= 1")
    if ";" in args.goal:
        p.error(f"--goal={args.goal!r}: one goal only (x,y,heading)")
    pol = policy.load_policy(args.policy)
    try:
        env = make_env(pol, args.goal)
    except ValueError as e:
        p.error(f"--goal: {e}")
    pol.check_env(env)
    tr = trace(pol, env, args.episodes, jax.random.PRNGKey(args.seed))
    figures = {
        "policy": args.policy,
        "goal": args.goal,
        "seed": args.seed,
        **summarise(tr, env.cfg.reach_radius),
    }
    write_json(args.out, figures)
    print(json.dumps(figures, indent=1))
    return figures


if __name__ == "__main__":
    main()
