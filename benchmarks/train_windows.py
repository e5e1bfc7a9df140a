"""The training robots' episodes of a run between transition counts: successes / falls / all.

Sums ``train/ended_success``, ``train/ended_fall`` and ``train/ended`` of ``metrics.jsonl``
over the chunks whose last transition lies in each window ``(lo, hi]``, one markdown row per
run. Used in ``docs/results.md`` for what a generation's handover does to its episodes.

    python benchmarks/train_windows.py docs/data/2026-12-18-cpu/stopped-session20/b6_front \
        --edges 0 200000 400000 600000
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
from collections.abc import Sequence

from bipedrl.plotting import read_metrics

KEYS = ("train/ended_success", "train/ended_fall", "train/ended")


def windows(rows: Sequence[dict], edges: Sequence[int]) -> list[tuple[int, int, int]]:
    """``(successes, falls, episodes)`` of the chunks ending in each ``(edges[i], edges[i+1]]``."""
    out = []
    for lo, hi in itertools.pairwise(edges):
        inside = [r for r in rows if lo < r["transitions"] <= hi and KEYS[0] in r]
        out.append(tuple(int(sum(r[k] for r in inside)) for k in KEYS))
    return out


def main(argv: list[str] | None = None) -> None:
    """Print the header and one row per RUN."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directory (its metrics.jsonl)")
    p.add_argument("--edges", nargs="+", type=int, required=True, help="transition counts")
    args = p.parse_args(argv)
    if len(args.edges) < 2 or sorted(args.edges) != args.edges:
        raise SystemExit(f"--edges: at least two increasing transition counts, not {args.edges}")
    try:
        runs = [(pathlib.Path(run).name, read_metrics(pathlib.Path(run))) for run in args.runs]
    except FileNotFoundError as e:
        raise SystemExit(str(e)) from None
    spans = [f"{lo / 1e6:g}–{hi / 1e6:g}M" for lo, hi in itertools.pairwise(args.edges)]
    print("| run | " + " | ".join(spans) + " |\n|---|" + "---|" * len(spans))
    for name, rows in runs:
        cells = [f"{s:,} / {f:,} / {n:,}" for s, f, n in windows(rows, args.edges)]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
