"""What a run writes as it goes: ``metrics.jsonl``, TensorBoard events, a progress line, curves."""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time
from types import TracebackType
from typing import Any

from tensorboardX import SummaryWriter

from bipedrl import plotting


class RunLogger:
    """Writes one JSON row per chunk to ``metrics.jsonl`` and TensorBoard; shows progress.

    Args:
        run_dir: the run directory.
        progress: show a progress line on stderr (redrawn in place on a terminal, one line per
            evaluation otherwise).
        write: write the files; ``False`` in every process of a multi-process run but the
            first, which alone writes the run's logs.
    """

    def __init__(self, run_dir: pathlib.Path, progress: bool = True, write: bool = True):
        self.run_dir = pathlib.Path(run_dir)
        self.progress = progress
        self._file = (self.run_dir / "metrics.jsonl").open("a") if write else None
        self._tb = SummaryWriter(str(self.run_dir / "tb")) if write else None
        self._tty = sys.stderr.isatty()
        self._stage = ""
        self._total = 0
        self._last_eval = ""
        self._t0 = time.perf_counter()

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def start_stage(self, index: int, task: str, total: int, done: int) -> None:
        """Begin the progress display of a stage."""
        self._stage = f"stage {index} {task}"
        self._total = total
        self._last_eval = ""
        if self.progress:
            print(f"[{self._stage}] from {done:,} of {total:,} transitions", file=sys.stderr)

    def record(
        self,
        *,
        stage: int,
        task: str,
        transitions: int,
        episodes: int,
        wall_s: float,
        values: dict[str, Any],
    ) -> None:
        """Write one row and update the progress line."""
        if self._file is None or self._tb is None:
            return
        row = {
            "stage": stage,
            "task": task,
            "transitions": transitions,
            "episodes": episodes,
            "wall_s": round(wall_s, 3),
            **{k: _clean(v) for k, v in values.items()},
        }
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()
        step = transitions
        for k, v in values.items():
            if isinstance(v, float | int) and math.isfinite(v):
                self._tb.add_scalar(f"stage{stage}/{k}", v, step)
        if "eval/score" in values:
            self._tb.flush()
            self._last_eval = (
                f"eval score {values['eval/score']:+.2f} "
                f"success {values['eval/success_rate']:.0%} falls {values['eval/fall_rate']:.0%}"
            )
        if self.progress:
            line = (
                f"[{self._stage}] {transitions:,}/{self._total:,} "
                f"({transitions / max(self._total, 1):.0%}) "
                f"{values.get('train/steps_per_s', 0.0):,.0f} steps/s "
                f"eps {values.get('train/epsilon', 0.0):.2f} {self._last_eval}"
            )
            if self._tty:
                print("\r" + line[:160].ljust(160), end="", file=sys.stderr, flush=True)
            elif "eval/score" in values:
                print(line, file=sys.stderr, flush=True)

    def end_stage(self) -> None:
        """Finish the stage's progress line."""
        if self.progress and self._tty:
            print(file=sys.stderr)

    def plot(self) -> pathlib.Path | None:
        """Draw ``curves.png`` (score and mean Q against episodes) from ``metrics.jsonl``;
        ``None`` where this logger writes nothing."""
        if self._file is None:
            return None
        self._file.flush()
        return plotting.plot_runs([self.run_dir], self.run_dir / "curves.png")

    def close(self) -> None:
        """Flush and close the files."""
        if self._file is not None:
            self._file.close()
        if self._tb is not None:
            self._tb.close()


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
