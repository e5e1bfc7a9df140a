"""Measure every scripted gait on the reference (C engine) simulator and print a Markdown table.

Run from the repository root::

    python benchmarks/gait_report.py            # 500 actions per gait, as the tests do
    python benchmarks/gait_report.py --steps 1000

Columns: displacement along the gait's direction per 100 actions (metres, world frame, from
the stand pose), turn per 100 actions (degrees), the largest heading excursion, the largest
distance from the start (for turns), whether the robot ever fell (also with ±0.02 rad reset
noise on the joints), and motor energy per metre travelled (J/m, or J/rad for turns).
"""

from __future__ import annotations

import argparse

import numpy as np

from bipedrl import gaits, reference, robots

AXIS = {"forward": (0, 1), "backward": (0, -1), "left": (1, 1), "right": (1, -1)}


def measure(robot: str, behaviour: str, steps: int, noise_seed: int | None = None) -> dict:
    """Roll out one gait and summarise it (see the module docstring for the fields)."""
    spec = robots.load(robot)
    qpos0 = spec.stand_qpos.copy()
    if noise_seed is not None:
        rng = np.random.default_rng(noise_seed)
        qpos0[spec.qpos_adr] += rng.uniform(-0.02, 0.02, spec.motors)
    traj = reference.rollout(robot, gaits.gait_actions(robot, behaviour, steps), qpos0)
    moved = traj.torso_pos[:, :2] - spec.stand_qpos[:2]
    energy = float(traj.energy.sum())
    out = {
        "fallen": bool(traj.fallen.any()),
        "turn_deg_per_100": float(np.degrees(traj.yaw[-1]) * 100 / steps),
        "max_heading_deg": float(np.degrees(np.abs(traj.yaw).max())),
        "max_dist_m": float(np.linalg.norm(moved, axis=1).max()),
        "energy_j": energy,
    }
    if behaviour in AXIS:
        axis, sign = AXIS[behaviour]
        d = sign * float(moved[-1, axis])
        out["move_m_per_100"] = d * 100 / steps
        out["energy_per_unit"] = energy / d if d > 0 else float("inf")
    else:
        out["move_m_per_100"] = float(np.linalg.norm(moved[-1])) * 100 / steps
        out["energy_per_unit"] = energy / abs(float(traj.yaw[-1]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args()
    print(
        "| robot | gait | move /100 act (m) | turn /100 act (°) | max heading (°) "
        "| max dist (m) | fell (noise) | energy (J/m or J/rad) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for robot in robots.ROBOTS:
        for behaviour in gaits.BEHAVIOURS:
            r = measure(robot, behaviour, args.steps)
            noisy = [measure(robot, behaviour, args.steps, s)["fallen"] for s in (0, 1, 2)]
            print(
                f"| {robot} | {behaviour} | {r['move_m_per_100']:.3f} | "
                f"{r['turn_deg_per_100']:+.1f} | {r['max_heading_deg']:.1f} | "
                f"{r['max_dist_m']:.3f} | {r['fallen']} ({sum(noisy)}/3) | "
                f"{r['energy_per_unit']:.1f} |"
            )


if __name__ == "__main__":
    main()
