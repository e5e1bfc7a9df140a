"""Plot control steps per second against the number of environments from the JSON of
``benchmarks/env_throughput.py`` (``bipedrl bench --out``), with the C baselines as lines.

    python benchmarks/plot_throughput.py bench_env.json docs/img/env_throughput.png
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main(argv: list[str] | None = None) -> None:
    """Read the JSON and write the plot."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bench_json")
    p.add_argument("out")
    args = p.parse_args(argv)
    with open(args.bench_json) as f:
        result = json.load(f)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for robot in sorted({r["robot"] for r in result["mjx"]}):
        rows = sorted(
            (r for r in result["mjx"] if r["robot"] == robot), key=lambda r: r["num_envs"]
        )
        n = [r["num_envs"] for r in rows]
        ax.plot(
            n, [r["env_control_steps_per_s"] for r in rows], "o-", label=f"{robot} MJX env step"
        )
        ax.plot(
            n, [r["physics_control_steps_per_s"] for r in rows], "s--", label=f"{robot} MJX physics"
        )
        for c in result["c"]:
            if c["robot"] == robot:
                ax.axhline(
                    c["c_rollout_control_steps_per_s"],
                    color="grey",
                    label=f"{robot} mujoco.rollout x{c['c_rollout_threads']}",
                )
                ax.axhline(
                    c["c_single_control_steps_per_s"],
                    color="grey",
                    linestyle=":",
                    label=f"{robot} C engine, 1 thread",
                )
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("environments")
    ax.set_ylabel("control steps (0.1 s actions) / s")
    ax.set_title(f"{result['device']} ({result['cpu_count']} CPU cores), {result['date']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(args.out)


if __name__ == "__main__":
    main()
