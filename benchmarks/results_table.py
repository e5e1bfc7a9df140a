"""Markdown rows of the results tables in ``docs/results.md`` from run directories.

Each RUN is a run directory of ``bipedrl train`` (its ``config.json`` and ``metrics.jsonl``)
and the ``bipedrl eval --json`` of its best parameters: ``RUN.eval.json`` beside it (as
``benchmarks/train_parallel.sh`` writes), else ``RUN/eval_gpu.json``; ``RUN=EVAL.json`` names
the file. One row per run: success, falls, timeouts, score, steps to goal, energy per metre
walked, cost of transport, transitions of the run and of its best chunk, episodes and wall
time to that chunk.

With ``--evals``, each argument is a ``bipedrl eval --json`` file instead (or ``FILE:KEY``, the
evaluation under KEY of a JSON file such as a shipped policy's ``eval.json``), and each row its
figures to a tenth of a percent (the differences between mirror rules are a few episodes):
file, mirror rule (with ``, stand RULE`` where its stand rule is not ``off``), episodes,
success, falls, timeouts, score, steps to goal, energy per metre walked and cost of
transport. ``--pool`` adds a row of all of them together (one policy, one
task, several seeds) and the 95 % Wilson intervals of its success and fall rates.

    python benchmarks/results_table.py OUT/b4_front_abs OUT/b6_front_abs=other.eval.json
    python benchmarks/results_table.py --evals docs/data/2026-12-18-cpu/mirror-rules/*.json
    python benchmarks/results_table.py --evals --pool \
        docs/data/2026-12-18-cpu/three-generation-mean/eval_seed{0,1_600,2}.json
    python benchmarks/results_table.py --evals --pool \
        bipedrl/policies/biped6/turn/eval.json:eval_cpu{,_seed1,_seed4}
"""

from __future__ import annotations

import argparse
import json
import pathlib
from collections.abc import Sequence

from bipedrl import robots
from bipedrl.checkpoint import CheckpointError
from bipedrl.evaluate import wilson_interval
from bipedrl.policy import resolve

#: Tasks whose goals are at the start: energy per metre is not reported for them.
NO_TRAVEL = ("balance", "turn")
#: ... nor below this straight-line travel of the torso, metres.
MIN_DISTANCE_M = 0.05
#: Standard gravity (m/s^2) for the cost of transport.
GRAVITY = 9.81

HEADER = (
    "| run | success | falls | timeouts | score | steps to goal | energy per metre "
    "| cost of transport | env steps: run (best at) | episodes to best | wall to best |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|"
)
EVAL_HEADER = (
    "| evaluation | mirror | episodes | success | falls | timeouts | score | steps to goal "
    "| energy per metre | cost of transport |\n|---|---|---|---|---|---|---|---|---|---|"
)


def robot_mass_kg(robot: str) -> float:
    """Total mass (kg) of ``robot``'s model."""
    model = robots.load(robot).model
    return float(sum(model.body_mass))


def eval_path(run: str) -> tuple[pathlib.Path, pathlib.Path]:
    """The run directory and its evaluation JSON for a RUN argument (see the module doc)."""
    run_dir, _, explicit = run.partition("=")
    path = pathlib.Path(run_dir)
    if explicit:
        return path, pathlib.Path(explicit)
    for candidate in (path.parent / f"{path.name}.eval.json", path / "eval_gpu.json"):
        if candidate.is_file():
            return path, candidate
    raise SystemExit(
        f"{run}: no evaluation JSON ({path.name}.eval.json beside it or eval_gpu.json in it); "
        "name one as RUN=EVAL.json"
    )


def training_summary(rows: Sequence[dict]) -> dict:
    """Totals of a run's ``metrics.jsonl`` rows up to the last stage's best evaluation.

    Transitions and episodes are counted per stage in the log, so the totals add the
    earlier stages' final counts to the best row's. ``wall_s`` is the process's seconds.

    Returns:
        ``run_transitions`` (all stages), ``best_transitions``, ``best_episodes`` and
        ``best_wall_s`` (``None`` where no evaluation became a best).
    """
    if not rows:
        raise SystemExit("metrics.jsonl has no rows")
    last_stage = max(r["stage"] for r in rows)
    final = {}
    for r in rows:
        final[r["stage"]] = r
    earlier_t = sum(final[s]["transitions"] for s in final if s < last_stage)
    earlier_e = sum(final[s]["episodes"] for s in final if s < last_stage)
    best = [r for r in rows if r["stage"] == last_stage and r.get("eval/new_best")]
    out = {"run_transitions": earlier_t + final[last_stage]["transitions"]}
    if best:
        b = best[-1]
        out.update(
            best_transitions=earlier_t + b["transitions"],
            best_episodes=earlier_e + b["episodes"],
            best_wall_s=b["wall_s"],
        )
    else:
        out.update(best_transitions=None, best_episodes=None, best_wall_s=None)
    return out


def _policy_robot(policy: str) -> str:
    """The robot of the policy an evaluation names (evaluations before session 20 lack it)."""
    return json.loads((resolve(policy) / "config.json").read_text())["env"]["robot"]


def _millions(n: int | None) -> str:
    return "–" if n is None else f"{n / 1e6:.1f}M"


def _figures(ev: dict, mass_kg: float, decimals: int) -> list[str]:
    """Success, falls, timeouts (percent to ``decimals`` places), score, steps to goal,
    energy per metre walked (J/m) and cost of transport of an evaluation JSON."""
    pct = lambda x: f"{100 * x:.{decimals}f} %"  # noqa: E731
    steps = f"{ev['mean_steps_to_goal']:.0f}" if ev["success_rate"] > 0 else "–"
    if ev["task"] not in NO_TRAVEL and ev["distance_m"] >= MIN_DISTANCE_M:
        per_m = ev["energy_per_episode_j"] / ev["distance_m"]
        energy, cot = f"{per_m:,.0f} J/m", f"{per_m / (mass_kg * GRAVITY):.1f}"
    else:
        energy = cot = "–"
    rates = [pct(ev[k]) for k in ("success_rate", "fall_rate", "timeout_rate")]
    return [*rates, f"{ev['score']:.2f}", steps, energy, cot]


def read_eval(name: str) -> tuple[str, dict]:
    """``FILE.json`` or ``FILE.json:KEY`` -> (row label, the ``bipedrl eval --json`` figures).

    The label is the file's stem, or ``DIR:KEY`` (the file's folder) for a key in the file.

    Raises:
        OSError: the file can't be read.
        ValueError: it is not JSON, or KEY is not in it.
    """
    path, key = pathlib.Path(name), None
    if not path.exists() and ":" in name:
        file, key = name.rsplit(":", 1)
        path = pathlib.Path(file)
    ev = json.loads(path.read_text())
    if key is None:
        return path.stem, ev
    evals = [k for k, v in ev.items() if isinstance(v, dict)]
    if key not in evals:
        raise ValueError(f"no evaluation {key!r} in {path}; it has {', '.join(evals)}")
    return f"{path.parent.name}:{key}", ev[key]


def rules(ev: dict) -> str:
    """The rules an evaluation acted by: ``"mean"``, or ``"off, stand hold"``."""
    stand = ev.get("stand", "off")
    return ev.get("mirror", "off") + ("" if stand == "off" else f", stand {stand}")


def eval_row(label: str, ev: dict, mass_kg: float) -> str:
    """One ``--evals`` markdown row of an evaluation JSON."""
    cells = [label, rules(ev), str(ev["episodes"]), *_figures(ev, mass_kg, 1)]
    return "| " + " | ".join(cells) + " |"


def pool(evals: Sequence[dict]) -> dict:
    """The evaluations of one task as one: rates, score, energy and travel weighted by
    episodes, steps to goal by successes. Raises ValueError naming the differing tasks."""
    tasks = sorted({ev["task"] for ev in evals})
    if len(tasks) != 1:
        raise ValueError(f"--pool needs evaluations of one task; these are of {', '.join(tasks)}")
    n = sum(ev["episodes"] for ev in evals)
    mean = lambda key: sum(ev[key] * ev["episodes"] for ev in evals) / n  # noqa: E731
    wins = [ev["success_rate"] * ev["episodes"] for ev in evals]
    steps = sum(w * ev["mean_steps_to_goal"] for w, ev in zip(wins, evals, strict=True))
    keys = ("success_rate", "fall_rate", "timeout_rate", "score", "energy_per_episode_j")
    return {
        "task": tasks[0],
        "mirror": "/".join(sorted({rules(ev) for ev in evals})),
        "episodes": n,
        "mean_steps_to_goal": steps / max(sum(wins), 1e-9),
        "distance_m": mean("distance_m"),
        **{k: mean(k) for k in keys},
    }


def interval_line(ev: dict) -> str:
    """The 95 % Wilson intervals of an evaluation's success and fall rates, in percent."""
    cells = []
    for name, key in (("success", "success_rate"), ("falls", "fall_rate")):
        low, high = wilson_interval(ev[key], ev["episodes"])
        cells.append(f"{name} {100 * ev[key]:.1f} % ({100 * low:.1f}–{100 * high:.1f} %)")
    return f"95 % intervals over {ev['episodes']} episodes: " + ", ".join(cells)


def row(label: str, ev: dict, summary: dict, mass_kg: float) -> str:
    """One markdown row from an evaluation JSON and a :func:`training_summary`."""
    best_e = "–" if summary["best_episodes"] is None else f"{summary['best_episodes']:,}"
    wall = "–" if summary["best_wall_s"] is None else f"{summary['best_wall_s']:.0f} s"
    cells = [
        label,
        *_figures(ev, mass_kg, 0),
        f"{_millions(summary['run_transitions'])} ({_millions(summary['best_transitions'])})",
        best_e,
        wall,
    ]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> None:
    """Print the header and one row per RUN."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="RUN", help="run directory, or RUN=EVAL.json")
    p.add_argument(
        "--evals", action="store_true", help="each RUN is a bipedrl eval --json file, or FILE:KEY"
    )
    p.add_argument("--pool", action="store_true", help="with --evals: add all of them as one row")
    args = p.parse_args(argv)
    if args.pool and not args.evals:
        raise SystemExit("--pool pools evaluation files: give --evals too")
    if args.evals:
        print(EVAL_HEADER)
        evals, robots_seen = [], set()
        for name in args.runs:
            try:
                label, ev = read_eval(name)
                robot = ev.get("robot") or _policy_robot(ev["policy"])
            except (OSError, ValueError, KeyError, CheckpointError) as e:
                raise SystemExit(f"{name}: {e}") from None
            evals.append(ev)
            robots_seen.add(robot)
            print(eval_row(label, ev, robot_mass_kg(robot)))
        if args.pool:
            if len(robots_seen) != 1:
                raise SystemExit(f"--pool needs one robot; these are of {sorted(robots_seen)}")
            try:
                pooled = pool(evals)
            except ValueError as e:
                raise SystemExit(str(e)) from None
            mass = robot_mass_kg(next(iter(robots_seen)))
            print(eval_row(f"pooled ({len(evals)} evaluations)", pooled, mass))
            print(f"\n{interval_line(pooled)}")
        return
    print(HEADER)
    for run in args.runs:
        run_dir, ev_path = eval_path(run)
        try:
            cfg = json.loads((run_dir / "config.json").read_text())
            with open(run_dir / "metrics.jsonl") as f:
                rows = [json.loads(line) for line in f if line.strip()]
            ev = json.loads(ev_path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise SystemExit(f"{run}: {e}") from None
        mass = robot_mass_kg(cfg["env"]["robot"])
        label = f"{run_dir.name} ({cfg['env']['robot']} {ev['task']}, {ev['episodes']} episodes)"
        print(row(label, ev, training_summary(rows), mass))


if __name__ == "__main__":
    main()
