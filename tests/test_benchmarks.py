"""Smoke tests of the benchmark scripts' ``--quick`` modes (not timings)."""

from __future__ import annotations

import importlib.util
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_throughput_quick_measures_the_loop_and_the_host_baseline(tmp_path):
    out = tmp_path / "train.json"
    _script("train_throughput").main(["--quick", "--robots", "biped4", "--out", str(out)])
    result = json.loads(out.read_text())
    (row,) = result["train"]
    (host,) = result["host_dqn"]
    assert row["train_env_steps_per_s"] > 0 and row["updates_per_s"] > 0
    assert row["env_only_steps_per_s"] > 0 and row["chunk_compile_s"] > 0
    assert row["replay_bytes_per_transition"] == 202, "96 int8 flags twice, action, reward, flags"
    assert host["host_env_steps_per_s"] > 0 and host["host_updates_per_s"] > 0


def test_chunk_speed_times_the_sharded_chunk():
    out = _script("chunk_speed").main(
        ["--envs", "4", "--chunk-steps", "4", "--batch", "16", "--chunks", "2"]
    )
    assert out["sharded_chunk"] is True
    assert 0 < out["best_chunk_s"] <= out["median_chunk_s"]


def test_plot_throughput_draws_the_committed_h100_figures(tmp_path):
    out = tmp_path / "env.png"
    data = ROOT / "docs" / "data" / "2026-12-15-h100" / "bench_env.json"
    _script("plot_throughput").main([str(data), str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
