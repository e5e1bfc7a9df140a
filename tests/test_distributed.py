"""Scale-out: the training chunk over several devices, and several processes joined by
``jax.distributed``. Both run in subprocesses: the device count of a process is fixed when
JAX starts (``--xla_force_host_platform_device_count``), and ``jax.distributed.initialize``
must come before any other JAX work."""

from __future__ import annotations

import json
import os
import pathlib
import socket
import subprocess
import sys
import textwrap

import pytest

from bipedrl import distributed

ROOT = pathlib.Path(__file__).resolve().parents[1]

# The chain config of tests/test_training.py, which the single-device run learns.
COMMON = textwrap.dedent(
    """
    import json, sys
    import jax
    import numpy as np
    from bipedrl import config, distributed, dqn, training
    from tests.test_training import CHAIN, _cfg
    from tests.toy_env import ChainEnv
    """
)

FOUR_DEVICES = COMMON + textwrap.dedent(
    """
    run_dir = sys.argv[1]
    cfg = _cfg()
    env = ChainEnv(CHAIN)
    mesh = distributed.make_mesh()
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], False, mesh)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(0), mesh)
    state, _ = chunk.run(state, np.zeros((), np.float32))
    shards = lambda x: sorted({tuple(s.data.shape) for s in x.addressable_shards})
    out = {
        "devices": jax.device_count(),
        "obs": shards(state.env_state.obs),
        "obs_devices": len(state.env_state.obs.sharding.device_set),
        "buffer_obs": shards(state.buffer.data.obs),
        "params": shards(jax.tree.leaves(state.learner.params.online)[0]),
        "params_replicated": jax.tree.leaves(state.learner.params.online)[0]
        .sharding.is_fully_replicated,
        # Every device applied the same averaged gradient step.
        "params_equal": all(
            np.array_equal(s.data, leaf.addressable_shards[0].data)
            for leaf in jax.tree.leaves(state.learner)
            for s in leaf.addressable_shards
        ),
        "num_envs": cfg.loop.num_envs,
        "obs_dim": state.env_state.obs.shape[1],
        "rows": cfg.replay.rows(cfg.loop.num_envs),
    }
    results = training.train(cfg, run_dir, env=env, progress=False)
    out["best"] = results[0].best
    print("RESULT " + json.dumps(out))
    """
)

PROCESS = COMMON + textwrap.dedent(
    """
    coordinator, count, index, run_dir, mode = sys.argv[1:6]
    distributed.initialize(coordinator, int(count), int(index))
    from bipedrl.runlog import RunLogger
    cfg = _cfg(total=4000)
    if mode == "interrupt":
        original = RunLogger.record
        def record(self, **kw):
            original(self, **kw)
            if kw["transitions"] >= 1600:
                raise KeyboardInterrupt("test")
        RunLogger.record = record
        try:
            training.train(cfg, run_dir, env=ChainEnv(CHAIN), progress=False)
        except KeyboardInterrupt:
            print("RESULT " + json.dumps({"interrupted": True, "process": jax.process_index()}))
        sys.exit(0)
    results = training.train(cfg, run_dir, env=ChainEnv(CHAIN), resume=True, progress=False)
    print("RESULT " + json.dumps({
        "process": jax.process_index(),
        "processes": jax.process_count(),
        "devices": jax.device_count(),
        "best": results[0].best,
    }))
    """
)


def _env(devices: int) -> dict[str, str]:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    for name in (distributed.ENV_COORDINATOR, distributed.ENV_NUM_PROCESSES):
        env.pop(name, None)
    env.pop(distributed.ENV_PROCESS_ID, None)
    return env


def _result(stdout: str) -> dict:
    lines = [line for line in stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, stdout
    return json.loads(lines[-1][len("RESULT ") :])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_four_devices_share_the_envs_and_buffer_and_learn_the_chain(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", FOUR_DEVICES, str(tmp_path / "run")],
        env=_env(4),
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = _result(proc.stdout)
    n, rows, dim = out["num_envs"], out["rows"], out["obs_dim"]
    assert out["devices"] == 4 and out["obs_devices"] == 4
    assert out["obs"] == [[n // 4, dim]], "each device holds a quarter of the environments"
    assert out["buffer_obs"] == [[rows, n // 4, dim]], "... and their replay columns"
    assert out["params_replicated"] and len(out["params"]) == 1 and out["params_equal"]
    # As the single-device run does (tests/test_training.py): the chain is solved.
    assert out["best"]["eval/success_rate"] == 1.0


def test_two_processes_train_together_and_leave_one_set_of_checkpoints(tmp_path):
    run_dir = tmp_path / "run"

    def launch(mode: str) -> list[dict]:
        port = _free_port()
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    PROCESS,
                    f"localhost:{port}",
                    "2",
                    str(i),
                    str(run_dir),
                    mode,
                ],
                env=_env(2),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                cwd=ROOT,
            )
            for i in range(2)
        ]
        outs = []
        for p in procs:
            stdout, stderr = p.communicate(timeout=600)
            assert p.returncode == 0, stderr[-3000:]
            outs.append(_result(stdout))
        return outs

    first = launch("interrupt")
    assert [o["process"] for o in first] == [0, 1] and all(o["interrupted"] for o in first)
    latest = sorted(p.name for p in (run_dir / "stage0-front" / "latest").iterdir())
    assert latest and all(name.isdigit() for name in latest)
    interrupted_at = max(int(name) for name in latest)
    assert interrupted_at >= 1600

    second = launch("resume")
    assert {o["processes"] for o in second} == {2} and {o["devices"] for o in second} == {4}
    assert second[0]["best"] == second[1]["best"], "both processes restored the same run"

    stage = run_dir / "stage0-front"
    assert sorted(p.name for p in run_dir.iterdir()) == sorted(
        ["config.json", "env.json", "metrics.jsonl", "tb", "curves.png", "stage0-front"]
    )
    assert len(list((run_dir / "tb").iterdir())) == 2, "one event file per run, process 0's"
    assert sorted(p.name for p in stage.iterdir()) == ["best", "done.json", "latest"]
    assert [p.name for p in (stage / "best").iterdir() if p.name.isdigit()] != []
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    steps = [r["transitions"] for r in rows]
    assert steps == sorted(set(steps)), "each chunk logged once, by one process"
    assert steps[0] == 400 and steps[-1] == 4000
    resumed = steps.index(interrupted_at)
    assert steps[resumed + 1] == interrupted_at + 400, "the resumed run went on from latest"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"coordinator": "localhost:1234"}, "missing --num-processes, --process-id"),
        ({"coordinator": "localhost", "num_processes": 2, "process_id": 0}, "HOST:PORT"),
        ({"coordinator": "h:1", "num_processes": 2, "process_id": 2}, r"--process-id=2.*\[0, 2\)"),
        ({"coordinator": "h:1", "num_processes": 0, "process_id": 0}, "--num-processes=0"),
    ],
)
def test_initialize_names_what_is_missing_or_wrong(kwargs, message, monkeypatch):
    for name in (distributed.ENV_COORDINATOR, distributed.ENV_NUM_PROCESSES):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.delenv(distributed.ENV_PROCESS_ID, raising=False)
    with pytest.raises(ValueError, match=message):
        distributed.initialize(**kwargs)


def test_initialize_reads_the_environment_and_is_a_no_op_without_it(monkeypatch):
    for name in (distributed.ENV_COORDINATOR, distributed.ENV_NUM_PROCESSES):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.delenv(distributed.ENV_PROCESS_ID, raising=False)
    assert distributed.initialize() is False
    monkeypatch.setenv(distributed.ENV_NUM_PROCESSES, "two")
    with pytest.raises(ValueError, match="JAX_NUM_PROCESSES='two' must be an integer"):
        distributed.initialize()
    monkeypatch.setenv(distributed.ENV_NUM_PROCESSES, "2")
    with pytest.raises(ValueError, match="missing --coordinator, --process-id"):
        distributed.initialize()


def test_uneven_batches_are_refused_with_the_field_named():
    with pytest.raises(ValueError, match=r"loop.num_envs=6 must be a multiple of the 4 devices"):
        distributed.check_divisible(6, 64, 4)
    with pytest.raises(ValueError, match=r"dqn.batch_size=30 must be a multiple of the 4"):
        distributed.check_divisible(8, 30, 4)
    distributed.check_divisible(8, 64, 4)
