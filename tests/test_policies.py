"""The policies shipped in ``bipedrl/policies`` load by name and do what docs/results.md says."""

from __future__ import annotations

import json

import pytest

import bipedrl
from bipedrl import cli
from bipedrl.policy import POLICIES_DIR

SHIPPED = sorted(
    f"{p.parent.parent.name}/{p.parent.name}" for p in POLICIES_DIR.glob("*/*/config.json")
)


def test_both_robots_ship_a_front_policy():
    assert {"biped4/front", "biped6/front"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_loads_by_name_and_matches_its_robot(name):
    robot, task = name.split("/")
    policy = bipedrl.load_policy(name)
    env = bipedrl.make_env(robot, task, observation=policy.config.env.observation)
    policy.check_env(env)
    assert policy.task == task and policy.config.env.robot == robot
    figures = json.loads((POLICIES_DIR / name / "eval.json").read_text())
    assert figures["eval_cpu"]["episodes"] == 100 * env.num_goals
    assert figures["eval_cpu"].get("mirror", "off") == policy.mirror, "figures of its own rule"
    assert figures["eval_cpu"].get("stand", "off") == policy.stand, "and its own stand"


def test_shipped_biped4_front_reaches_its_goal_on_the_cpu(capsys):
    capsys.readouterr()
    assert cli.main(["eval", "biped4/front", "--episodes", "16", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 16 and out["task"] == "front"
    # docs/results.md: 99-100 % success and 0-1 % falls over 100-300 episodes on the CPU.
    assert out["success_rate"] >= 14 / 16, "the shipped policy reaches its goal"
    assert out["fall_rate"] <= 1 / 16
    assert out["mean_steps_to_goal"] > 0


def _figures(ev: dict) -> str:
    """``ev`` as results.md's status table writes it: "success / falls / score (episodes)"."""
    pct = [f"{round(ev[k] * 100, 1):g}" for k in ("success_rate", "fall_rate")]
    return f"{pct[0]} / {pct[1]} / {ev['score']:.2f} ({ev['episodes']})"


def _status_rows() -> dict[str, list[str]]:
    """docs/results.md's "Where each behaviour stands" rows, by policy name -> their cells."""
    text = (POLICIES_DIR.parent.parent / "docs" / "results.md").read_text()
    table = text.split("## Where each behaviour stands", 1)[1].split("\n\n")[2]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        behaviour = cells[1].split()[0].strip("`,")
        rows[f"{cells[0]}/{behaviour}"] = cells
    return rows


@pytest.mark.parametrize("name", SHIPPED)
def test_results_status_table_states_each_shipped_policys_own_figures(name):
    row = _status_rows()[name]
    figures = json.loads((POLICIES_DIR / name / "eval.json").read_text())
    assert _figures(figures["eval_cpu"]) in row[2], f"seed 0 of {name}: {row[2]}"
    if "eval_cpu_seed1" in figures:
        assert _figures(figures["eval_cpu_seed1"]) in row[3], f"seed 1 of {name}: {row[3]}"
    ev = figures["eval_cpu"]
    stand = ev.get("stand", "off")
    assert row[6] == ev.get("mirror", "off") + ("" if stand == "off" else f", stand {stand}")
