"""Smoke tests of the benchmark scripts' ``--quick`` modes (not timings)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib

import numpy as np
import pytest

from bipedrl import bench
from bipedrl.checkpoint import CheckpointError
from bipedrl.env_config import parse_physics
from bipedrl.policy import load_policy, resolve

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_throughput_quick_measures_the_loop_and_the_host_baseline(tmp_path, monkeypatch):
    out = tmp_path / "train.json"
    module = _script("train_throughput")
    env_rows = []

    def env_only(*args, **kwargs):
        env_rows.append(bench.bench_mjx(*args, **kwargs))
        return env_rows[-1]

    monkeypatch.setattr(module, "bench_mjx", env_only)
    module.main(["--quick", "--robots", "biped4", "--out", str(out)])
    # The environment alone is timed without the physics-only rollout (a compile saved).
    (env_row,) = env_rows
    assert env_row["env_compile_s"] > 0 and "physics_compile_s" not in env_row
    result = json.loads(out.read_text())
    (row,) = result["train"]
    (host,) = result["host_dqn"]
    assert row["train_env_steps_per_s"] > 0 and row["updates_per_s"] > 0
    assert row["env_only_steps_per_s"] > 0 and row["chunk_compile_s"] > 0
    # Each observation once: 96 int8 flags, action, reward, two flags and the ring slot, and
    # per robot one ring entry and the pending successor (under a byte a transition).
    assert 110 < row["replay_bytes_per_transition"] < 111
    # 1M transitions on 16,384 robots: 61 rows of 110 bytes, 2 more observations and a head
    # per robot, the row and filled counters.
    assert row["replay_bytes_1m"] == 61 * 16384 * 110 + 16384 * (2 * 96 + 4) + 8
    assert host["host_env_steps_per_s"] > 0 and host["host_updates_per_s"] > 0


def test_train_throughput_config_is_valid_past_the_presets_eval_interval():
    """65,536 robots fill the gpu preset's evaluation interval in under one chunk."""
    module = _script("train_throughput")
    cfg = module.train_config("biped4", 65536, quick=False)
    assert cfg.loop.eval_every == 65536 * cfg.loop.chunk_steps
    assert module.train_config("biped4", 65536, False, chunk_steps=64).loop.chunk_steps == 64
    assert module.train_config("biped4", 1024, False).loop.eval_every == 8_388_608
    assert module.train_config("biped4", 1024, False).env.observation == "binary"
    rich = module.train_config("biped6", 4, True, observation="rich", compact_obs=True)
    assert rich.env.observation == "rich" and rich.replay.compact_obs
    assert not module.train_config("biped4", 1024, False).replay.compact_obs


def test_chunk_speed_times_the_sharded_chunk():
    out = _script("chunk_speed").main(
        ["--envs", "4", "--chunk-steps", "4", "--batch", "16", "--chunks", "2"]
    )
    assert out["sharded_chunk"] is True
    assert 0 < out["best_chunk_s"] <= out["median_chunk_s"]


def test_plot_throughput_draws_the_committed_h100_figures(tmp_path):
    out = tmp_path / "env.png"
    data = ROOT / "docs" / "data" / "2026-12-15-h100-bench" / "bench_env.json"
    _script("plot_throughput").main([str(data), str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_throughput_draws_the_committed_training_sweep(tmp_path):
    """A training sweep's JSON draws its two curves per robot and the host loop's line."""
    import matplotlib.pyplot as plt

    module = _script("plot_throughput")
    data = ROOT / "docs" / "data" / "2026-12-20-h200-bench" / "bench_train_sweep.json"
    result = json.loads(data.read_text())
    _, ax = plt.subplots()
    module._plot_train(ax, result)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert sorted(lines) == [
        "biped4 environment alone",
        "biped4 host-side DQN loop (CleanRL's pattern)",
        "biped4 training loop",
    ]
    counts = [r["num_envs"] for r in result["train"]]
    assert list(lines["biped4 training loop"].get_xdata()) == sorted(counts)
    plt.close("all")
    out = tmp_path / "train.png"
    module.main([str(data), str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_throughput_draws_one_robot_a_file_on_one_plot(tmp_path, capsys):
    """The H100 sweep of session 42 (a file per robot) draws both robots; mixing kinds fails."""
    module = _script("plot_throughput")
    sweep = ROOT / "docs" / "data" / "2026-12-21-h100" / "session42" / "train_sweep"
    files = [sweep / "train_sweep_biped4.json", sweep / "train_sweep_biped6.json"]
    merged = module.merge([json.loads(f.read_text()) for f in files], [str(f) for f in files])
    assert sorted({r["robot"] for r in merged["train"]}) == ["biped4", "biped6"]
    assert len(merged["train"]) == 6 and len(merged["host_dqn"]) == 2
    out = tmp_path / "both.png"
    module.main([*map(str, files), str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    env = ROOT / "docs" / "data" / "2026-12-15-h100-bench" / "bench_env.json"
    with pytest.raises(SystemExit):
        module.main([str(files[0]), str(env), str(tmp_path / "mixed.png")])
    assert "training and environment results mixed" in capsys.readouterr().err


def test_env_benchmark_keeps_the_baselines_and_finished_rows_when_cut_short(tmp_path, monkeypatch):
    """A sweep killed mid-way (a device call's timeout) leaves its JSON with what it measured."""
    monkeypatch.setattr(bench, "bench_c", lambda robot, **_: {"robot": robot})

    def fake_mjx(robot, n, *_):
        if n > 4:
            raise KeyboardInterrupt  # not caught as a per-count failure, like a kill
        return {"robot": robot, "num_envs": n}

    monkeypatch.setattr(bench, "bench_mjx", fake_mjx)
    out = tmp_path / "env.json"
    args = argparse.Namespace(
        robots=["biped4"],
        envs=[4, 8],
        actions=2,
        repeats=1,
        physics="mjcf",
        quick=False,
        out=str(out),
    )
    with pytest.raises(KeyboardInterrupt):
        bench.run(args)
    kept = json.loads(out.read_text())
    assert kept["c"] == [{"robot": "biped4"}]
    assert kept["mjx"] == [{"robot": "biped4", "num_envs": 4}]


def test_env_benchmark_records_the_count_that_does_not_fit_and_goes_on(tmp_path, monkeypatch):
    """Past the largest count that fits, the failure is kept in the JSON (the memory's limit)
    and the next robot's sweep still runs."""

    def fake_mjx(robot, n, *_):
        if robot == "biped4" and n > 4:
            raise RuntimeError("RESOURCE_EXHAUSTED: Out of memory allocating 123 bytes")
        return {
            "robot": robot,
            "num_envs": n,
            "env_control_steps_per_s": 1.0,
            "physics_control_steps_per_s": 1.0,
            "env_compile_s": 1.0,
            "env_device_bytes": 2e6,
        }

    monkeypatch.setattr(bench, "bench_mjx", fake_mjx)
    monkeypatch.setattr(
        bench,
        "bench_c",
        lambda robot, **_: {
            "robot": robot,
            "c_single_control_steps_per_s": 1.0,
            "c_rollout_control_steps_per_s": 1.0,
            "c_rollout_threads": 1,
        },
    )
    out = tmp_path / "env.json"
    args = argparse.Namespace(
        robots=["biped4", "biped6"],
        envs=[4, 8, 16],
        actions=2,
        repeats=1,
        physics="mjcf",
        quick=False,
        out=str(out),
    )
    bench.run(args)
    kept = json.loads(out.read_text())
    assert [(r["robot"], r["num_envs"]) for r in kept["mjx"]] == [
        ("biped4", 4),
        ("biped6", 4),
        ("biped6", 8),
        ("biped6", 16),
    ]
    (failed,) = kept["failed"]
    assert failed["robot"] == "biped4" and failed["num_envs"] == 8
    assert failed["error"].startswith("RuntimeError: RESOURCE_EXHAUSTED")


def test_bench_mjx_refuses_to_time_nothing():
    with pytest.raises(ValueError, match="physics_only and full_env are both off"):
        bench.bench_mjx("biped4", 4, 1, 1, full_env=False, physics_only=False)


def test_physics_settings_quick_measures_each_variant_against_the_reference(tmp_path, monkeypatch):
    out = tmp_path / "physics.json"
    coarse = "substeps=2,iterations=1,ls_iterations=2,solver=cg"
    module = _script("physics_settings")
    # The random-target timing is bench.bench_mjx (its physics overrides are tested through
    # `bipedrl bench --physics`); here, that each variant passes its own physics and keeps
    # the figures, without two more compiles.
    calls = []

    def fake_bench_mjx(robot, n, actions, repeats, physics, full_env):
        calls.append((robot, n, actions, repeats, physics, full_env))
        return {"physics_compile_s": 1.0 + len(calls), "physics_control_steps_per_s": 7.0}

    monkeypatch.setattr(module, "bench_mjx", fake_bench_mjx)
    module.main(["--quick", "--robots", "biped4", "--variants", coarse, "mjcf", "--out", str(out)])
    variants = [parse_physics("mjcf"), parse_physics(coarse)]
    assert calls == [("biped4", 4, 2, 1, v, False) for v in variants]
    result = json.loads(out.read_text())
    assert result["quick"] is True and result["references"] == {"biped4": "mjcf"}
    ref, row = result["rows"]
    assert (ref["variant"], row["variant"]) == ("mjcf", coarse), "the reference runs first"
    settings = [
        tuple(r[k] for k in ("substeps", "timestep_s", "iterations", "ls_iterations", "solver"))
        for r in (ref, row)
    ]
    assert settings == [(5, 0.02, 4, 6, "newton"), (2, 0.05, 1, 2, "cg")], (
        "the MJCF's, then the override"
    )
    for r in (ref, row):
        assert r["num_envs"] == 4 and r["gait_actions"] == 5
        assert r["gait_control_steps_per_s"] > 0 and r["gait_compile_s"] > 0
        steps = r["gait_control_steps_per_s"] * r["substeps"]
        assert r["gait_physics_steps_per_s"] == pytest.approx(steps)
        assert r["random_control_steps_per_s"] == 7.0
        assert 0.0 <= r["frac_nonfinite"] <= r["frac_fallen"] <= 1.0
        assert abs(r["forward_m_mean"]) < 0.2, "5 actions move the torso centimetres"
    assert (ref["random_compile_s"], row["random_compile_s"]) == (2.0, 3.0)
    assert ref["is_reference"] and not row["is_reference"]
    assert ref["forward_dev_m"] == 0.0 and ref["end_xy_dev_m_mean"] == 0.0
    assert row["forward_dev_m"] == row["forward_m_mean"] - ref["forward_m_mean"]
    assert row["end_xy_dev_m_mean"] > 0.0, "a coarser physics ends somewhere else"


def test_results_table_reproduces_the_committed_front_rows(capsys):
    data = ROOT / "docs" / "data" / "2026-12-15-h100"
    _script("results_table").main([str(data / "biped4-paper-binary-A")])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    cells = [c.strip() for c in last.strip("|").split("|")]
    # docs/results.md, run A: 49 % / 12 % / 39 %, score -0.02, 263 steps, 587 J/m, CoT 29.9,
    # 8.4M transitions (best at 7.3M), 51,475 episodes and 178 s to the best chunk.
    assert cells[1:] == [
        "49 %", "12 %", "39 %", "-0.02", "263", "587 J/m", "29.9",
        "8.4M (7.3M)", "51,475", "178 s",
    ]  # fmt: skip


def test_results_table_prints_evaluations_to_a_tenth_of_a_percent(capsys, tmp_path):
    data = ROOT / "docs" / "data" / "2026-12-18-cpu" / "mirror-rules"
    _script("results_table").main(["--evals", str(data / "biped4_three.mean.s1.json")])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    cells = [c.strip() for c in last.strip("|").split("|")]
    # docs/results.md, "The mirror rule": biped4/three with mean, 600 episodes of seed 1.
    assert cells == [
        "biped4_three.mean.s1", "mean", "600", "97.7 %", "2.3 %", "0.0 %", "0.95", "184",
        "125 J/m", "6.4",
    ]  # fmt: skip
    moved = json.loads((data / "biped4_three.mean.s1.json").read_text())
    (tmp_path / "moved.json").write_text(json.dumps({**moved, "policy": "gone", "robot": "biped4"}))
    _script("results_table").main(["--evals", str(tmp_path / "moved.json")])
    assert capsys.readouterr().out.splitlines()[-1].endswith("| 125 J/m | 6.4 |"), "its own robot"
    (tmp_path / "held.json").write_text(json.dumps({**moved, "stand": "hold"}))
    _script("results_table").main(["--evals", str(tmp_path / "held.json")])
    assert "| held | mean, stand hold | 600 |" in capsys.readouterr().out, "its stand rule"
    bad = tmp_path / "bad.json"
    bad.write_text('{"policy": "biped9/front"}')
    with pytest.raises(SystemExit, match="bad.json: biped9/front: neither a run directory"):
        _script("results_table").main(["--evals", str(bad)])


def test_results_table_pools_seeds_with_their_intervals(capsys):
    data = ROOT / "docs" / "data" / "2026-12-18-cpu"
    seeds = [data / "three-generation-mean" / f"eval_seed{s}.json" for s in ("0", "1_600", "2")]
    _script("results_table").main(["--evals", "--pool", *map(str, seeds)])
    lines = capsys.readouterr().out.strip().splitlines()
    cells = [c.strip() for c in lines[-3].strip("|").split("|")]
    # docs/results.md, "`three` chosen under the rule it acts by": 1,174 of 1,200, 23 falls.
    assert cells[:7] == [
        "pooled (3 evaluations)",
        "mean",
        "1200",
        "97.8 %",
        "1.9 %",
        "0.3 %",
        "0.96",
    ]
    assert lines[-1] == (
        "95 % intervals over 1200 episodes: success 97.8 % (96.8–98.5 %), falls 1.9 % (1.3–2.9 %)"
    )
    far = data / "mirror-rules" / "biped4_far.mean.s0.json"
    with pytest.raises(SystemExit, match="one task; these are of far, three"):
        _script("results_table").main(["--evals", "--pool", str(seeds[0]), str(far)])
    with pytest.raises(SystemExit, match="give --evals too"):
        _script("results_table").main(["--pool", str(seeds[0])])


def test_results_table_reads_a_policys_eval_json_by_key(capsys):
    # The session-31 biped6/turn's figures, as it shipped them (its eval.json).
    figures = ROOT / "docs" / "data" / "2026-12-20-cpu" / "session31-b6-turn-mean" / "eval.json"
    keys = ("eval_cpu", "eval_cpu_seed1", "eval_cpu_seed4")
    _script("results_table").main(["--evals", "--pool", *(f"{figures}:{k}" for k in keys)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split("|")[1].strip() for line in lines[2:5]] == [
        f"session31-b6-turn-mean:{k}" for k in keys
    ]
    # docs/results.md, "biped6 `sideways` and `turn` through a CPU generation": 4,200 episodes.
    assert lines[-1] == (
        "95 % intervals over 4200 episodes: success 91.6 % (90.7–92.4 %), falls 8.4 % (7.6–9.3 %)"
    )
    missing = "no evaluation 'eval_gpu' in .*turn-mean/eval.json; it has eval_cpu, eval_cpu_seed1, "
    with pytest.raises(SystemExit, match=missing):
        _script("results_table").main(["--evals", f"{figures}:eval_gpu"])


def test_every_committed_evaluation_can_be_tabulated_on_a_clean_checkout(monkeypatch):
    """`results_table.py --evals` needs each evaluation's robot (its mass gives the cost of
    transport): an evaluation under docs/data names it, or names a policy that
    `bipedrl.policy.resolve` finds inside the repository (a shipped name, or a docs/data
    folder from the root, where docs/results.md's commands run), and never only a run
    directory of the machine that made it."""
    monkeypatch.chdir(ROOT)
    unreadable = []
    for path in sorted((ROOT / "docs" / "data").rglob("*.json")):
        ev = json.loads(path.read_text())
        if not isinstance(ev, dict) or "success_rate" not in ev or "robot" in ev:
            continue
        try:
            inside = ROOT in resolve(ev.get("policy", "")).resolve().parents
        except CheckpointError:
            inside = False
        if not inside:
            unreadable.append(f"{path.relative_to(ROOT)}: {ev.get('policy')}")
    assert not unreadable, unreadable


def test_train_windows_counts_the_episodes_around_the_handover(capsys):
    run = ROOT / "docs" / "data" / "2026-12-18-cpu" / "stopped-session20" / "b6_front"
    _script("train_windows").main([str(run), "--edges", "0", "200000", "400000"])
    # docs/results.md, "what the handover does to biped6": the chunk ending at 208,000
    # (the handover at 200,000 inside it) counts in the second window.
    assert capsys.readouterr().out.splitlines()[-1] == (
        "| b6_front | 4,971 / 513 / 5,484 | 433 / 2,185 / 2,631 |"
    )
    with pytest.raises(SystemExit, match="at least two increasing"):
        _script("train_windows").main([str(run), "--edges", "400000", "0"])


def test_results_table_adds_earlier_stages_to_the_last_stages_best():
    summary = _script("results_table").training_summary(
        [
            {"stage": 0, "transitions": 100, "episodes": 10, "wall_s": 1.0},
            {"stage": 0, "transitions": 200, "episodes": 30, "wall_s": 2.0, "eval/new_best": 1.0},
            {"stage": 1, "transitions": 100, "episodes": 5, "wall_s": 3.0, "eval/new_best": 1.0},
            {"stage": 1, "transitions": 200, "episodes": 9, "wall_s": 4.0},
        ]
    )
    assert summary == {
        "run_transitions": 400,
        "best_transitions": 300,
        "best_episodes": 35,
        "best_wall_s": 3.0,
    }


def test_hold_baseline_stands_until_a_push_topples_it(tmp_path):
    out = tmp_path / "hold.json"
    rows = _script("hold_baseline").main(
        ["--robots", "biped4", "--push-speeds", "0.6", "--episodes", "4", "--out", str(out)]
    )
    (row,) = rows
    assert row["fall_rate"] == 1.0 and row["success_rate"] == 0.0
    # The first push comes with the 50th action; the pose topples within a few seconds of it.
    assert 50 <= row["mean_steps_to_fall"] <= 80
    # (Unpushed, the held pose stands for 500 actions: tests/test_robots.py.)
    assert json.loads(out.read_text())["rows"][0]["push_speed"] == 0.6


def test_benchmark_scripts_refuse_bad_physics_before_running(capsys):
    with pytest.raises(SystemExit) as exit_info:
        _script("physics_settings").main(["--variants", "mjcf", "soles=boxes"])
    assert exit_info.value.code == 2
    assert "--variants/--reference: env.physics.soles='boxes'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--physics", "torso_contacts=maybe"])
    assert exit_info.value.code == 2
    assert "--physics: physics 'torso_contacts=maybe'" in capsys.readouterr().err


def test_replay_write_quick_times_every_stored_dtype(tmp_path):
    out = tmp_path / "replay.json"
    _script("replay_write").main(["--quick", "--out", str(out)])
    rows = json.loads(out.read_text())["dtypes"]
    assert [r["dtype"] for r in rows] == ["float32", "float16", "bfloat16"]
    assert all(r["write_s"] > 0 and r["read_s"] > 0 for r in rows)


def test_large_cpu_batch_does_not_hang():
    """1,024 biped4 environments for 20 actions on the CPU through ``bipedrl.batching``: with
    jaxlib 0.10's batched LAPACK kernels a plain ``vmap`` of this size hangs on a 2-core
    machine (the same probe without ``chunked``)."""
    row = _script("cpu_batch_hang").probe("biped4", 1024, 20, chunked=True, timeout=240)
    assert row["result"] == "ran", row["result"]


def test_hang_probe_refuses_bad_sizes():
    with pytest.raises(SystemExit):
        _script("cpu_batch_hang").main(["--envs", "0"])


def test_fall_trace_tells_where_a_fall_started():
    """Three synthetic episodes of 6 actions: one tips out of the disc and falls, one reaches
    its goal, one is still going when the trace ends."""
    module = _script("fall_trace")
    t, n = 6, 3
    live = np.ones((t, n), bool)
    live[5:, 0] = False  # ended by the fall at action 4
    live[4:, 1] = False  # ended by the success at action 3
    fall = np.zeros((t, n), bool)
    fall[4, 0] = True
    fall[5, 0] = True  # after the end: ignored
    success = np.zeros((t, n), bool)
    success[3, 1] = True
    dist = np.full((t, n), 0.02)
    dist[2:, 0] = [0.12, 0.2, 0.3, 0.3]  # leaves the 0.1 m disc at action 2
    tilt = np.zeros((t, n))
    tilt[:, 0] = [4.0, 8.0, 25.0, 40.0, 60.0, 60.0]
    tilt[:, 1] = [1.0, 3.0, 2.0, 1.0, 90.0, 90.0]  # 90 after its end: ignored
    yaw = np.zeros((t, n))
    yaw[:, 0] = [5.0, 40.0, 80.0, 110.0, 135.0, 135.0]
    on_goal = dist <= 0.1  # episode 0 stands on its goal after actions 0 and 1, then tips
    held = np.zeros((t, n), bool)
    held[0, 0] = True  # the action that reached the goal is not one taken standing there
    tr = {"live": live, "fall": fall, "success": success, "dist_m": dist, "tilt_deg": tilt}
    tr = {**tr, "on_goal": on_goal, "held": held}
    out = module.summarise({**tr, "yaw_deg": yaw}, reach_radius=0.1)
    assert out["episodes"] == 3
    assert out["fall_rate"] == pytest.approx(1 / 3)
    assert out["success_rate"] == pytest.approx(1 / 3)
    falls = out["falls"]
    assert falls["count"] == 1 and falls["mean_actions_to_fall"] == 5
    assert falls["dist_to_goal_at_fall_m_p10_p50_p90"] == [0.3] * 3
    assert falls["left_disc_fraction"] == 1.0
    assert falls["actions_from_leaving_to_fall_median"] == 2
    assert falls["tilt_on_leaving_deg_p10_p50_p90"] == [25.0] * 3
    assert falls["tilt_3_actions_before_leaving_deg_p10_p50_p90"] == [4.0] * 3  # clipped at 0
    assert falls["turned_at_fall_counts"] == [0, 0, 0, 0, 1, 0, 0]  # 130 degrees
    assert falls["after_goal_count"] == 1 and falls["actions_from_goal_to_fall_median"] == 4
    assert falls["after_goal_never_held_count"] == 1
    held[2, 0] = True  # one hold while it stood there
    again = module.summarise({**tr, "held": held, "yaw_deg": yaw}, reach_radius=0.1)["falls"]
    assert again["after_goal_count"] == 1 and again["after_goal_never_held_count"] == 0
    wins = out["successes"]
    assert wins["count"] == 1 and wins["mean_actions_to_goal"] == 4
    assert wins["max_tilt_deg_p50_p90_p99"] == [3.0] * 3
    # A fall on the way to a goal it never reached left no disc.
    dist[:, 0] = 0.5
    tr = {**tr, "dist_m": dist, "on_goal": dist <= 0.1, "yaw_deg": yaw}
    walk = module.summarise(tr, reach_radius=0.1)["falls"]
    assert walk["left_disc_fraction"] == 0.0
    assert walk["after_goal_count"] == 0 and walk["actions_from_goal_to_fall_median"] is None
    assert walk["tilt_on_leaving_deg_p10_p50_p90"] is None
    assert walk["dist_to_goal_at_fall_m_p10_p50_p90"] == [0.5] * 3


def test_fall_trace_runs_the_evaluators_episodes(tmp_path):
    """The trace of a shipped policy replays ``bipedrl eval``'s episodes (same keys, same
    rules): the same outcomes and actions to the goal."""
    import jax

    from bipedrl import evaluate

    module = _script("fall_trace")
    out = tmp_path / "trace.json"
    args = ["biped4/turn", "--goal", "0,0,-90", "--episodes", "3", "--seed", "2"]
    figures = module.main([*args, "--out", str(out)])
    assert json.loads(out.read_text()) == figures
    pol = load_policy("biped4/turn")
    env = module.make_env(pol, "0,0,-90")
    ev = jax.jit(evaluate.make_evaluator(env, pol.q_function(), 3))
    ref = jax.device_get(ev(pol.params, jax.random.PRNGKey(2)))
    assert figures["success_rate"] == pytest.approx(float(ref["success_rate"]))
    assert figures["fall_rate"] == pytest.approx(float(ref["fall_rate"]))
    assert figures["successes"]["mean_actions_to_goal"] == pytest.approx(
        float(ref["mean_steps_to_goal"])
    )
    assert figures["falls"]["after_goal_count"] == round(3 * float(ref["fall_after_goal_rate"]))
    with pytest.raises(SystemExit):
        module.main(["biped4/turn", "--goal", "0,0,90;0,0,-90"])


class _Parsed(Exception):
    """Raised in place of parsing, once a script's parser is built."""


def _parser(main, argv: list[str], monkeypatch) -> argparse.ArgumentParser:
    """The parser ``main`` builds, caught at its ``parse_args`` (nothing runs)."""
    seen = {}

    def grab(self, *_args, **_kwargs):
        seen["parser"] = self
        raise _Parsed

    with monkeypatch.context() as m:
        m.setattr(argparse.ArgumentParser, "parse_args", grab)
        with pytest.raises(_Parsed):
            main(argv)
    return seen["parser"]


def _invocations(text: str):
    """(script or ``bipedrl`` subcommand, its ``--options``) of every call in a shell script."""
    import re
    import shlex

    joined = re.sub(r"\\\n", " ", text)
    for line in joined.splitlines():
        line = line.split(" #", 1)[0]
        for m in re.finditer(r"python3? (?:-m bipedrl (\w+)|benchmarks/(\w+)\.py)(.*)", line):
            try:
                tokens = shlex.split(m.group(3))
            except ValueError:  # an unbalanced quote closed on a later line
                tokens = m.group(3).split()
            options = []
            for t in tokens:
                if t in ("|", "&&", ";", ")") or t.startswith((">", "2>")):
                    break
                if t.startswith("--"):
                    options.append(t.split("=", 1)[0].rstrip("\"'"))
            yield (f"bipedrl {m.group(1)}" if m.group(1) else m.group(2)), options


def test_the_device_scripts_call_only_options_that_exist(monkeypatch):
    """Every shell script in benchmarks/ parses, and every option it passes to `bipedrl` or to
    a benchmark script is one that script takes: a renamed flag would cost a device call."""
    import subprocess

    from bipedrl import cli

    parsers = {}

    def options_of(target: str) -> set[str]:
        if target not in parsers:
            if target.startswith("bipedrl "):
                root = _parser(cli.main, [target.split()[1]], monkeypatch)
                (sub,) = [a for a in root._actions if isinstance(a, argparse._SubParsersAction)]
                parser = sub.choices[target.split()[1]]
            else:
                parser = _parser(_script(target).main, [], monkeypatch)
            parsers[target] = set(parser._option_string_actions)
        return parsers[target]

    scripts = sorted((ROOT / "benchmarks").glob("*.sh"))
    calls = 0
    for script in scripts:
        subprocess.run(["bash", "-n", str(script)], check=True)
        for target, options in _invocations(script.read_text()):
            calls += 1
            unknown = [o for o in options if o not in options_of(target)]
            assert not unknown, f"{script.name}: {target} has no option {unknown}"
    assert calls > 30  # the scripts' calls were found


def test_invocations_are_read_across_continuation_lines():
    text = "python3 benchmarks/env_throughput.py --envs 4 \\\n"
    text += '  --physics "$fast" --out x.json | tee a\n'
    text += 'python3 -m bipedrl eval "$out" --episodes 100 --json > "$out.json"  # --not-this\n'
    assert list(_invocations(text)) == [
        ("env_throughput", ["--envs", "--physics", "--out"]),
        ("bipedrl eval", ["--episodes", "--json"]),
    ]
