"""Reliability (issue 9): physics and numerical faults, interruption, bad input, long runs.

Every guarantee in docs/reliability.md has a test here. The trainer is exercised on the fast
chain MDP; the biped only for its physics-fault handling (the shared ``compiled4`` step).
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bipedrl
from bipedrl import actions, checkpoint, cli, config, distributed, dqn, load_policy, training
from bipedrl.env import MAX_QVEL

from .toy_env import ChainEnv

ROOT = pathlib.Path(__file__).resolve().parent.parent
CHAIN = 8


def _cfg(total: int = 2000, hidden: tuple[int, ...] = (16,), **loop) -> config.TrainConfig:
    loop = {"num_envs": 8, "chunk_steps": 25, "eval_every": 800, "eval_episodes": 2, **loop}
    return config.TrainConfig(
        dqn=config.DQNConfig(
            hidden=hidden,
            learning_rate=3e-3,
            batch_size=32,
            target_period=50,
            epsilon_decay_steps=1000,
            random_steps=200,
        ),
        replay=config.ReplayConfig(capacity=2000),
        loop=config.LoopConfig(total_steps=total, **loop),
    )


def _rows(run_dir: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _digest(folder: pathlib.Path) -> dict[str, str]:
    """Every file under ``folder`` -> its SHA-256."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _steps(folder: pathlib.Path) -> list[int]:
    """Finished Orbax steps in ``folder`` (temporary folders of a save in flight excluded)."""
    if not folder.is_dir():
        return []
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit())


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory) -> pathlib.Path:
    run_dir = tmp_path_factory.mktemp("rel") / "run"
    training.train(_cfg(), run_dir, env=ChainEnv(CHAIN), progress=False)
    return run_dir


# -- 1. physics faults ----------------------------------------------------------------------


def test_a_physics_fault_ends_the_episode_as_a_finite_fall(compiled4):
    env = compiled4.env
    state = compiled4.reset("front")(jax.random.split(jax.random.PRNGKey(0), 4))
    qvel = state.pipeline_state.qvel
    qvel = qvel.at[0, 0].set(jnp.nan).at[1, 2].set(10 * MAX_QVEL)
    state = state.replace(pipeline_state=state.pipeline_state.replace(qvel=qvel))
    nxt = compiled4.step(state, jnp.full((4,), actions.hold(env.motors), jnp.int32))
    np.testing.assert_array_equal(nxt.done, [1, 1, 0, 0])
    np.testing.assert_array_equal(nxt.metrics["fall"], [1, 1, 0, 0])
    np.testing.assert_array_equal(nxt.metrics["nonfinite"], [1, 1, 0, 0])
    assert float(nxt.reward[0]) == float(nxt.reward[1]) == -1.0, "a fault is a terminal fall"
    for name, x in {"obs": nxt.obs, "reward": nxt.reward, **nxt.metrics}.items():
        assert np.all(np.isfinite(np.asarray(x, np.float64))), name
    assert np.all(np.isfinite(nxt.pipeline_state.qpos))
    assert np.all(np.abs(nxt.pipeline_state.qvel) <= MAX_QVEL)


class FaultyChainEnv(ChainEnv):
    """The chain, whose step 5 of every episode returns a NaN observation and reward."""

    def step(self, state, action):
        nxt = super().step(state, action)
        bad = nxt.info["t"] == 5
        return nxt.replace(
            obs=jnp.where(bad, jnp.nan, nxt.obs), reward=jnp.where(bad, jnp.nan, nxt.reward)
        )


def test_nonfinite_transitions_never_reach_the_buffer_and_training_goes_on():
    cfg = _cfg()
    env = FaultyChainEnv(CHAIN)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], teacher=False)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(0))
    faults = 0.0
    for _ in range(6):
        state, m = chunk.run(state, jnp.zeros(()))
        faults += float(m["nonfinite"])
        for leaf in jax.tree.leaves(state.buffer):
            assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    assert faults > 0, "the faults were counted"
    assert float(m["updated"]) > 0 and np.isfinite(float(m["loss"]))
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(state.learner.params))
    # The faulted step ended its episode: the chain is reset, so no episode reaches t = 6.
    assert int(jnp.max(state.env_state.info["t"])) <= 5


# -- 2. numerical faults --------------------------------------------------------------------


def test_nonfinite_parameters_stop_training_and_keep_the_last_good_checkpoints(
    tmp_path, monkeypatch
):
    poison_after = 60  # gradient updates; the first evaluation and saves come before
    make = dqn.make_learner

    def poisoned(*args, **kw):
        learner = make(*args, **kw)

        def update(ls, batch, taught=None):
            new, m = learner.update(ls, batch, taught)
            nan = lambda p: jnp.where(new.updates > poison_after, jnp.nan, p)  # noqa: E731
            params = new.params.replace(online=jax.tree.map(nan, new.params.online))
            return new.replace(params=params), m

        return learner._replace(update=update)

    snapshots: list[dict[str, str]] = []
    record = training.RunLogger.record

    def snapshot(self, **kw):
        record(self, **kw)
        snapshots.append(_digest(run_dir / "stage0-front"))

    monkeypatch.setattr(training.dqn, "make_learner", poisoned)
    monkeypatch.setattr(training.RunLogger, "record", snapshot)
    run_dir = tmp_path / "run"
    cfg = _cfg(eval_every=200)
    with pytest.raises(training.NonFiniteError, match="non-finite .*parameters.*untouched"):
        training.train(cfg, run_dir, env=ChainEnv(CHAIN), progress=False)
    assert snapshots, "some chunks were good"
    assert _digest(run_dir / "stage0-front") == snapshots[-1], "nothing written after the NaN"
    ckpt = checkpoint.StageCheckpoints(run_dir / "stage0-front")
    like = dqn.make_learner(cfg.dqn, 3, 0).init(jax.random.PRNGKey(0), jnp.zeros((1, CHAIN + 1)))
    params, _ = ckpt.restore_best(like.params.online)
    saved, _ = ckpt.restore_latest(training._resumable(training.TrainState(
        env_state=None, buffer=None, learner=like, key=jax.random.PRNGKey(0),
        transitions=jnp.int32(0), episodes=jnp.int32(0),
    )))  # fmt: skip
    ckpt.close()
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves((params, saved)))


# -- 3. interruption ------------------------------------------------------------------------

_SCRIPT = """
import faulthandler, signal, sys, time
faulthandler.register(signal.SIGUSR1)  # the test dumps the stacks if the process hangs
from bipedrl import training
from bipedrl.runlog import RunLogger
from tests.test_reliability import CHAIN, _cfg
from tests.toy_env import ChainEnv

record = RunLogger.record
def slow(self, **kw):
    record(self, **kw)
    time.sleep(0.15)  # a slow chunk, so that the parent can interrupt mid-run
RunLogger.record = slow
try:
    training.train(_cfg(total={total}), sys.argv[1], env=ChainEnv(CHAIN), progress=False)
except KeyboardInterrupt:
    sys.exit(130)  # as bipedrl.cli does
"""


def _start(run_dir: pathlib.Path, total: int) -> subprocess.Popen:
    code = _SCRIPT.format(total=total)
    return subprocess.Popen([sys.executable, "-c", code, str(run_dir)], cwd=ROOT)


def _wait_for_latest(proc: subprocess.Popen, latest: pathlib.Path, at_least: int) -> None:
    deadline = time.monotonic() + 90
    while not _steps(latest) or _steps(latest)[-1] < at_least:
        assert proc.poll() is None, "the training process ended early"
        assert time.monotonic() < deadline, "no latest checkpoint appeared"
        time.sleep(0.02)


def test_sigkill_mid_run_loses_at_most_one_chunk_and_resume_completes(tmp_path):
    run_dir = tmp_path / "run"
    total, chunk = 4000, _cfg().loop.chunk_transitions()
    proc = _start(run_dir, total)
    latest = run_dir / "stage0-front" / "latest"
    _wait_for_latest(proc, latest, 3 * chunk)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(30) == -signal.SIGKILL
    on_disk = _steps(latest)[-1]
    logged = _rows(run_dir)[-1]["transitions"]
    assert logged <= on_disk <= logged + chunk, "latest is saved after every chunk"
    results = training.train(None, run_dir, env=ChainEnv(CHAIN), resume=True, progress=False)
    steps = [r["transitions"] for r in _rows(run_dir)]
    resumed = steps[steps.index(logged) + 1 :]
    assert resumed[0] == on_disk + chunk, "continues from the last saved chunk"
    assert resumed[-1] == total and results[0].best is not None


def test_sigterm_saves_latest_at_the_last_chunk_and_exits_130(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start(run_dir, 40000)
    latest = run_dir / "stage0-front" / "latest"
    _wait_for_latest(proc, latest, 2 * _cfg().loop.chunk_transitions())
    proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(120)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)  # stacks to stderr, shown with the failure
        time.sleep(2)
        proc.kill()
        pytest.fail("the training process did not exit within 120 s of SIGTERM")
    assert code == 130
    last_chunk = _rows(run_dir)[-1]["transitions"]
    assert _steps(latest)[-1] == last_chunk
    assert not [p for p in latest.iterdir() if not p.name.isdigit()], "no half-written save"


def test_in_process_interrupt_restores_the_signal_handlers(tmp_path, monkeypatch):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)

    def interrupt(self, **kw):
        os.kill(os.getpid(), signal.SIGTERM)  # delivered as KeyboardInterrupt
        time.sleep(0.1)

    monkeypatch.setattr(training.RunLogger, "record", interrupt)
    with pytest.raises(KeyboardInterrupt):
        training.train(_cfg(), tmp_path / "run", env=ChainEnv(CHAIN), progress=False)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert _steps(tmp_path / "run" / "stage0-front" / "latest") == [_cfg().loop.chunk_transitions()]


_KILL_IN_SAVE = """
import os, signal, sys
import jax.numpy as jnp
from orbax.checkpoint._src.path import async_path
from bipedrl import checkpoint

ckpt = checkpoint.StageCheckpoints(sys.argv[1])
ckpt.save_best(1, {"w": jnp.ones(3)}, {"score": 1.0})

async def killed(src, dst):  # everything written, not yet renamed into place
    os.kill(os.getpid(), signal.SIGKILL)

async_path.rename = killed
ckpt.save_best(2, {"w": jnp.full(3, 2.0)}, {"score": 2.0})
"""


def test_a_kill_during_a_save_leaves_the_previous_best(tmp_path):
    code = textwrap.dedent(_KILL_IN_SAVE)
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert any("tmp" in p.name for p in (tmp_path / "best").iterdir()), "killed mid-save"
    ckpt = checkpoint.StageCheckpoints(tmp_path)
    params, meta = ckpt.restore_best({"w": jnp.zeros(3)})
    ckpt.save_best(3, {"w": jnp.full(3, 3.0)}, {"score": 3.0})
    again, _ = ckpt.restore_best({"w": jnp.zeros(3)})
    ckpt.close()
    np.testing.assert_array_equal(params["w"], np.ones(3))
    assert meta == {"score": 1.0}
    np.testing.assert_array_equal(again["w"], np.full(3, 3.0))


# -- 4. bad input ---------------------------------------------------------------------------


def _damage(run_dir: pathlib.Path, how: str, tmp_path: pathlib.Path) -> pathlib.Path:
    """Damage the best checkpoint of a copy of ``run_dir``; return the damaged step folder."""
    best = run_dir / "stage0-front" / "best"
    step = best / str(_steps(best)[-1])
    files = [p for p in step.rglob("*") if p.is_file()]
    if how == "missing":
        for p in files:
            if p.parent.name == "params" or "params" in p.parts[len(step.parts) :]:
                p.unlink()
    elif how == "truncated":
        for p in files:
            p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    elif how == "garbled":
        for p in files:
            p.write_bytes(os.urandom(max(p.stat().st_size, 16)))
    elif how == "foreign":
        other = tmp_path / "other"
        training.train(_cfg(total=400, hidden=(7,)), other, env=ChainEnv(CHAIN), progress=False)
        theirs = other / "stage0-front" / "best"
        shutil.rmtree(step / "params")
        shutil.copytree(theirs / str(_steps(theirs)[-1]) / "params", step / "params")
    return step


@pytest.mark.parametrize("how", ["missing", "truncated", "garbled", "foreign"])
def test_a_damaged_checkpoint_is_refused_by_path_and_left_as_it_is(
    chain_run, tmp_path, capsys, how
):
    run_dir = tmp_path / "run"
    shutil.copytree(chain_run, run_dir)
    step = _damage(run_dir, how, tmp_path)
    before = _digest(run_dir)
    with pytest.raises(checkpoint.CheckpointError) as e:
        load_policy(run_dir)
    assert str(run_dir) in str(e.value)
    capsys.readouterr()
    assert cli.main(["eval", str(run_dir), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "bipedrl: error:" in err and str(step.parent) in err
    assert _digest(run_dir) == before, "the run is left untouched"


def test_a_damaged_latest_checkpoint_stops_resume_by_path(chain_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(chain_run, run_dir)
    (run_dir / "stage0-front" / "done.json").unlink()
    latest = run_dir / "stage0-front" / "latest"
    for p in (latest / str(_steps(latest)[-1])).rglob("*"):
        if p.is_file():
            p.write_bytes(b"not a checkpoint")
    before = _digest(run_dir / "stage0-front")
    with pytest.raises(checkpoint.CheckpointError, match=str(latest)):
        training.train(None, run_dir, env=ChainEnv(CHAIN), resume=True, progress=False)
    assert _digest(run_dir / "stage0-front") == before


def test_a_policy_refuses_an_environment_of_another_robot(chain_run):
    policy = load_policy(chain_run, env=ChainEnv(CHAIN))
    with pytest.raises(ValueError, match=r"trained on biped4 \(3 actions.*ChainEnv \(3 actions"):
        load_policy(chain_run, env=ChainEnv(CHAIN + 2))
    biped4 = bipedrl.make_env("biped4", "front")
    biped6 = bipedrl.make_env("biped6", "front")
    as_biped4 = type(policy)(
        params=None,
        config=policy.config,
        stage=0,
        task="front",
        num_actions=biped4.num_actions,
        motors=biped4.motors,
        observation_size=biped4.observation_size,
        meta={},
    )
    as_biped4.check_env(biped4)
    with pytest.raises(ValueError, match=r"biped4 \(81 actions, 4 motors.*biped6 \(729 actions"):
        as_biped4.check_env(biped6)


def test_an_unwritable_run_directory_is_a_run_error(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("a file, not a folder")
    with pytest.raises(training.RunError, match="cannot write the run directory"):
        training.train(_cfg(), blocker / "run", env=ChainEnv(CHAIN), progress=False)
    assert cli.main(["train", "--quiet", "-o", str(blocker / "run")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert blocker.read_text() == "a file, not a folder"


@pytest.mark.parametrize("motors", [4, 6])
@settings(deadline=None, max_examples=50)
@given(data=st.data())
def test_action_encode_decode_round_trip(motors, data):
    dirs = data.draw(st.lists(st.sampled_from([-1, 0, 1]), min_size=motors, max_size=motors))
    index = actions.encode(dirs)
    assert 0 <= index < actions.num_actions(motors)
    np.testing.assert_array_equal(actions.decode(index, motors), dirs)
    i = data.draw(st.integers(0, actions.num_actions(motors) - 1))
    assert actions.encode(np.asarray(actions.decode(i, motors))) == i


# -- 5. long runs ---------------------------------------------------------------------------


def test_host_and_device_memory_stay_flat_over_many_chunks():
    cfg = _cfg(chunk_steps=5, num_envs=4)
    env = ChainEnv(CHAIN)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], teacher=False)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(0))

    def run(n: int):
        nonlocal state
        for _ in range(n):
            state, m = chunk.run(state, jnp.zeros(()))
            row = {k: float(v) for k, v in jax.device_get(m).items()}  # as the host loop does
        return row

    run(20)  # warm-up: compilation and caches
    arrays = len(jax.live_arrays())
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    row = run(200)
    grown = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert len(jax.live_arrays()) <= arrays, "nothing accumulates on the device"
    assert grown < 256 * 1024, f"host memory grew by {grown} bytes over 200 chunks"
    assert chunk.traces() == 1 and row["updated"] > 0


def test_signal_during_a_save_is_raised_after_it_and_saves_nothing_twice(tmp_path, monkeypatch):
    original = checkpoint.StageCheckpoints.save_latest
    calls = []

    def save_then_signal(self, step, state, meta):
        original(self, step, state, meta)
        calls.append(step)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # held back until the save block ends

    monkeypatch.setattr(checkpoint.StageCheckpoints, "save_latest", save_then_signal)
    with pytest.raises(KeyboardInterrupt):
        training.train(_cfg(), tmp_path / "run", env=ChainEnv(CHAIN), progress=False)
    chunk = _cfg().loop.chunk_transitions()
    assert calls == [chunk, 2 * chunk]
    assert _steps(tmp_path / "run" / "stage0-front" / "latest")[-1] == 2 * chunk
