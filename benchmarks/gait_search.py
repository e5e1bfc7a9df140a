"""Cross-entropy search for an open-loop gait period of one robot and behaviour.

This reproduces how the tables of :mod:`bipedrl.gaits` were found. A gait is a period of
``--period`` direction rows (one row of ``-1/0/+1`` per motor per 0.1 s action, as
:func:`bipedrl.actions.encode` takes them), tiled to ``--steps`` actions. Each candidate is
rolled out on MuJoCo's C engine with the exact action semantics of
:func:`bipedrl.reference.rollout` (targets start at ``stand_ctrl``, move by ``action_step``
(or ``--action-step``) per action and are clipped to the control range, ``substeps``
physics steps per action), in parallel worker processes, from the ``stand`` keyframe and from
``--noise`` extra starts with uniform ±0.02 rad noise on the joint angles (the environment's
reset noise). Its score is the *worst* over those starts, so gaits that only work thanks to
one lucky chaotic slip score badly.

Per start, the score is (falls score ``-1 + fraction of the rollout survived``):

* ``forward``/``backward``/``left``/``right``: final displacement along the wanted axis,
  capped at ``--move-cap`` metres, minus ``0.3 ×`` the sideways displacement, minus
  ``6 ×`` the heading excursion beyond ``--max-heading`` degrees (radians);
* ``turn_left``/``turn_right``: ``0.3 ×`` the final turn (radians, capped at ``--turn-cap``
  degrees) minus ``6 ×`` the largest distance from the start beyond ``--max-drift`` metres;

each minus ``0.05 ×`` the largest torso tilt (radians). The cross-entropy method keeps an
independent categorical distribution per (row, motor) over ``{-1, 0, +1}``, samples
``--samples`` tables per iteration, and moves the distribution 30 % of the way toward the
frequencies of the ``--elite`` best. ``--init`` starts it concentrated (p = 0.6) on the
current table of :mod:`bipedrl.gaits` instead of uniform.

Run from the repository root, e.g.::

    python benchmarks/gait_search.py biped4 forward --seed 0 --iters 20
    python benchmarks/gait_search.py biped6 forward --init --seed 3 --out best.json

It prints the best score per iteration and finally the best table as direction rows, ready
to paste into ``bipedrl/gaits.py``; then check it with ``benchmarks/gait_report.py`` and
``tests/test_gaits.py`` (which use :mod:`bipedrl.reference` directly).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import multiprocessing.pool
import os

import mujoco
import numpy as np

from bipedrl import gaits, reference, robots

#: Behaviour -> (horizontal axis, sign) of the wanted displacement.
AXIS = {"forward": (0, 1), "backward": (0, -1), "left": (1, 1), "right": (1, -1)}


_SIM: Simulator | None = None


class Simulator:
    """C-engine rollouts of direction tables from the stand pose (and noisy starts)."""

    def __init__(
        self, robot: str, steps: int, noise: int, action_step: float = 0.0, noise_seed: int = 100
    ) -> None:
        self.spec = robots.load(robot)
        self.model = self.spec.model
        self.steps = steps
        self.action_step = action_step or self.spec.params.action_step
        self.data = mujoco.MjData(self.model)
        self.starts = [self.spec.stand_qpos.copy()]
        for k in range(1, noise + 1):
            q = self.spec.stand_qpos.copy()
            rng = np.random.default_rng(noise_seed + k)
            q[self.spec.qpos_adr] += rng.uniform(-0.02, 0.02, self.spec.motors)
            self.starts.append(q)

    def targets(self, rows: np.ndarray) -> np.ndarray:
        """Direction rows ``(P, M)`` -> motor targets ``(steps, M)``, as the environment."""
        spec = self.spec
        dirs = np.resize(rows, (self.steps, spec.motors)).astype(float)
        target = spec.stand_ctrl.astype(float).copy()
        out = np.empty((self.steps, spec.motors))
        for t in range(self.steps):
            target = target + dirs[t] * self.action_step
            target = np.clip(target, spec.ctrl_low, spec.ctrl_high)
            out[t] = target
        return out

    def run_one(self, rows: np.ndarray) -> np.ndarray:
        """``(S, steps, 7)`` torso free-joint ``qpos`` after each action, from every start.

        Step for step what :func:`bipedrl.reference.rollout` does (without the bookkeeping).
        """
        model, data = self.model, self.data
        targets = self.targets(rows)
        out = np.empty((len(self.starts), self.steps, 7))
        for s, q in enumerate(self.starts):
            mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            for t in range(self.steps):
                data.ctrl[:] = targets[t]
                for _ in range(self.spec.substeps):
                    mujoco.mj_step(model, data)
                out[s, t] = data.qpos[:7]
        return out

    def run(self, tables: np.ndarray, pool: multiprocessing.pool.Pool | None = None):
        """Roll out tables ``(N, P, M)`` -> ``(N, S, steps, 7)`` torso ``qpos``."""
        if pool is None:
            return np.stack([self.run_one(t) for t in tables])
        return np.stack(pool.map(_run_one, list(tables), chunksize=1))


def _init_worker(robot: str, steps: int, noise: int, action_step: float) -> None:
    global _SIM
    _SIM = Simulator(robot, steps, noise, action_step)


def _run_one(rows: np.ndarray) -> np.ndarray:
    assert _SIM is not None
    return _SIM.run_one(rows)


def yaw_tilt(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading (unwrapped along the last time axis) and tilt of ``(..., T, 4)`` quaternions."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)), axis=-1)
    tilt = np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0))
    return yaw, tilt


def score(qpos: np.ndarray, behaviour: str, spec: robots.RobotSpec, args: argparse.Namespace):
    """Scores ``(...,)`` of torso trajectories ``(..., T, 7)`` (see the module docstring)."""
    pos = qpos[..., :3] - spec.stand_qpos[:3]
    yaw, tilt = yaw_tilt(qpos[..., 3:7])
    steps = qpos.shape[-2]
    fall = (qpos[..., 2] < spec.params.fall_height) | (tilt > np.deg2rad(spec.params.fall_tilt_deg))
    if behaviour in AXIS:
        axis, sign = AXIS[behaviour]
        move = np.minimum(sign * pos[..., -1, axis], args.move_cap)
        heading = np.maximum(0.0, np.abs(yaw).max(-1) - np.deg2rad(args.max_heading))
        s = move - 0.3 * np.abs(pos[..., -1, 1 - axis]) - 6 * heading
    else:
        sign = 1 if behaviour == "turn_left" else -1
        turn = np.minimum(sign * yaw[..., -1], np.deg2rad(args.turn_cap))
        dist = np.linalg.norm(pos[..., :2], axis=-1).max(-1)
        s = 0.3 * turn - 6 * np.maximum(0.0, dist - args.max_drift)
    s = s - 0.05 * tilt.max(-1)
    return np.where(fall.any(-1), -1 + fall.argmax(-1) / steps, s)


def search(args: argparse.Namespace) -> tuple[float, np.ndarray]:
    sim = Simulator(args.robot, args.steps, args.noise, args.action_step)
    pool = multiprocessing.Pool(
        args.workers or os.cpu_count(),
        _init_worker,
        (args.robot, args.steps, args.noise, args.action_step),
    )
    m = sim.spec.motors
    rng = np.random.default_rng(args.seed)
    p = np.full((args.period, m, 3), 1 / 3)
    if args.init:
        current = np.array(
            [reference.decode(a, m) for a in gaits.GAITS[args.robot][args.behaviour]]
        )
        p = np.resize(np.full((1, 1, 3), 0.2), (current.shape[0], m, 3)).copy()
        p[np.arange(current.shape[0])[:, None], np.arange(m)[None], current + 1] = 0.6
        args.period = current.shape[0]
    best = (-np.inf, None)
    for it in range(args.iters):
        cum = p.cumsum(-1)
        u = rng.random((args.samples, args.period, m, 1))
        tables = (u > cum).sum(-1) - 1  # (N, P, M) in {-1, 0, 1}
        if it == 0 and args.init:
            tables[0] = current
        sc = score(sim.run(tables, pool), args.behaviour, sim.spec, args).min(-1)
        elite = np.argsort(sc)[-args.elite :]
        if sc[elite[-1]] > best[0]:
            best = (float(sc[elite[-1]]), tables[elite[-1]].copy())
        freq = np.stack([(tables[elite] == k - 1).mean(0) for k in range(3)], -1)
        p = np.clip(0.7 * p + 0.3 * freq, 0.02, 1)
        p /= p.sum(-1, keepdims=True)
        print(f"iter {it:3d}  best {best[0]:+.3f}  elite mean {sc[elite].mean():+.3f}", flush=True)
    pool.close()
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", choices=robots.ROBOTS)
    parser.add_argument("behaviour", choices=gaits.BEHAVIOURS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument("--samples", type=int, default=48)
    parser.add_argument("--elite", type=int, default=6)
    parser.add_argument("--period", type=int, default=16)
    parser.add_argument("--steps", type=int, default=500, help="actions per rollout")
    parser.add_argument("--noise", type=int, default=4, help="noisy starts besides the stand")
    parser.add_argument("--init", action="store_true", help="start from the current table")
    parser.add_argument(
        "--action-step",
        type=float,
        default=0.0,
        help="radians per +1/-1 action (0: the robot's, 0.1); what a faster robot would need",
    )
    parser.add_argument("--move-cap", type=float, default=0.6)
    parser.add_argument("--turn-cap", type=float, default=180.0)
    parser.add_argument("--max-heading", type=float, default=12.0)
    parser.add_argument("--max-drift", type=float, default=0.07)
    parser.add_argument("--workers", type=int, default=0, help="processes (0: all CPUs)")
    parser.add_argument("--out", help="write {robot, behaviour, seed, score, rows} as JSON here")
    args = parser.parse_args()
    best, rows = search(args)
    print(f"best score {best:+.3f}")
    for r in rows:
        print("        (" + ", ".join(f"{v:+d}" if v else " 0" for v in r) + "),")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {
                    "robot": args.robot,
                    "behaviour": args.behaviour,
                    "seed": args.seed,
                    "score": best,
                    "rows": rows.tolist(),
                },
                f,
            )


if __name__ == "__main__":
    main()
