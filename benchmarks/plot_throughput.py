"""Plot control steps per second against the number of environments, baselines as lines.

From the JSON of ``benchmarks/env_throughput.py`` (``bipedrl bench --out``: the MJX
environment and physics against the C engine and ``mujoco.rollout``) or of
``benchmarks/train_throughput.py`` (the jitted training loop and the environment alone
against the host-side DQN loop).

    python benchmarks/plot_throughput.py bench_env.json docs/img/env_throughput.png
    python benchmarks/plot_throughput.py bench_train.json docs/img/train_throughput.png

Several JSONs of one kind from one device (one robot a file, say) draw on one plot.
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def _by_count(rows: list[dict], robot: str) -> list[dict]:
    """``robot``'s rows in ascending order of ``num_envs``."""
    return sorted((r for r in rows if r["robot"] == robot), key=lambda r: r["num_envs"])


def _baseline(ax, steps_per_s: float, what: str, robot: str, linestyle: str = "-") -> None:
    """A baseline's control steps per second as a grey horizontal line."""
    ax.axhline(steps_per_s, color="grey", linestyle=linestyle, label=f"{robot} {what}")


def _plot_env(ax, result: dict) -> None:
    """The MJX environment step and physics alone, the C engine's two baselines as lines."""
    for robot in sorted({r["robot"] for r in result["mjx"]}):
        rows = _by_count(result["mjx"], robot)
        n = [r["num_envs"] for r in rows]
        ax.plot(
            n, [r["env_control_steps_per_s"] for r in rows], "o-", label=f"{robot} MJX env step"
        )
        ax.plot(
            n, [r["physics_control_steps_per_s"] for r in rows], "s--", label=f"{robot} MJX physics"
        )
        for c in result["c"]:
            if c["robot"] == robot:
                threads = c["c_rollout_threads"]
                _baseline(
                    ax, c["c_rollout_control_steps_per_s"], f"mujoco.rollout x{threads}", robot
                )
                _baseline(ax, c["c_single_control_steps_per_s"], "C engine, 1 thread", robot, ":")


def _plot_train(ax, result: dict) -> None:
    """The training loop and the environment alone, the host-side DQN loop as a line."""
    for robot in sorted({r["robot"] for r in result["train"]}):
        rows = _by_count(result["train"], robot)
        n = [r["num_envs"] for r in rows]
        ax.plot(n, [r["train_env_steps_per_s"] for r in rows], "o-", label=f"{robot} training loop")
        ax.plot(
            n, [r["env_only_steps_per_s"] for r in rows], "s--", label=f"{robot} environment alone"
        )
        for h in result["host_dqn"]:
            if h["robot"] == robot:
                _baseline(
                    ax, h["host_env_steps_per_s"], "host-side DQN loop (CleanRL's pattern)", robot
                )


_ROWS = {"train": ("train", "host_dqn"), "env": ("mjx", "c")}


def merge(results: list[dict], names: list[str]) -> dict:
    """One result from several benchmark JSONs of one kind and one device, rows concatenated.

    Raises:
        ValueError: the files mix training and environment results, or devices (named).
    """
    kinds = {("train" if "train" in r else "env") for r in results}
    if len(kinds) > 1:
        raise ValueError(f"{', '.join(names)}: training and environment results mixed")
    devices = {r["device"] for r in results}
    if len(devices) > 1:
        raise ValueError(f"{', '.join(names)}: results of several devices {sorted(devices)}")
    merged = dict(results[0])
    for key in _ROWS[kinds.pop()]:
        merged[key] = [row for r in results for row in r[key]]
    return merged


def main(argv: list[str] | None = None) -> None:
    """Read the JSONs and write the plot."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bench_json", nargs="+")
    p.add_argument("out")
    args = p.parse_args(argv)
    loaded = []
    for name in args.bench_json:
        with open(name) as f:
            loaded.append(json.load(f))
    try:
        result = merge(loaded, args.bench_json)
    except ValueError as e:
        p.error(str(e))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if "train" in result:
        _plot_train(ax, result)
    else:
        _plot_env(ax, result)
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
