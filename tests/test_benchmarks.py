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
