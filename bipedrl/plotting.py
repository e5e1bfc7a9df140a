"""Learning curves from ``metrics.jsonl``: score and mean Q against episodes (the paper's figures
6 and 8), and success, falls, TD loss and throughput against environment steps."""

from __future__ import annotations

import json
import pathlib
from collections.abc import Sequence
from typing import Any

#: (metric key, axis label) of each panel; the first two are against episodes.
PANELS = (
    ("eval/score", "normalised score"),
    ("eval/q_mean", "mean Q of taken actions"),
    ("eval/success_rate", "success rate"),
    ("eval/fall_rate", "fall rate"),
    ("train/loss", "TD loss"),
    ("train/steps_per_s", "environment steps / s"),
)


def read_metrics(run_dir: pathlib.Path) -> list[dict[str, Any]]:
    """The rows of a run's ``metrics.jsonl`` (a truncated last line is skipped)."""
    path = pathlib.Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no metrics (is {run_dir} a bipedrl run directory?)")
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def plot_runs(run_dirs: Sequence[pathlib.Path], out: pathlib.Path) -> pathlib.Path:
    """Draw the panels for one or several runs on one figure and save it as PNG.

    Episodes and steps are counted across stages, so a curriculum reads left to right.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for run in run_dirs:
        rows = read_metrics(run)
        label = pathlib.Path(run).name
        offsets = _stage_offsets(rows)
        for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
            pts = [
                (
                    r["episodes"] + offsets[r["stage"]][0]
                    if key in ("eval/score", "eval/q_mean")
                    else r["transitions"] + offsets[r["stage"]][1],
                    r[key],
                )
                for r in rows
                if r.get(key) is not None
            ]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, marker="." if len(pts) < 50 else None, label=label)
            ax.set_title(title)
            ax.set_xlabel("episodes" if key in ("eval/score", "eval/q_mean") else "env steps")
            ax.grid(alpha=0.3)
    if len(run_dirs) > 1:
        axes.flat[0].legend()
    out = pathlib.Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _stage_offsets(rows: list[dict[str, Any]]) -> dict[int, tuple[int, int]]:
    """Cumulative (episodes, transitions) before each stage."""
    last: dict[int, tuple[int, int]] = {}
    for r in rows:
        last[r["stage"]] = (r["episodes"], r["transitions"])
    offsets, ep, tr = {}, 0, 0
    for stage in sorted(last):
        offsets[stage] = (ep, tr)
        ep += last[stage][0]
        tr += last[stage][1]
    return offsets
