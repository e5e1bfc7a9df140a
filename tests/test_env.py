"""The environment contract, for both robots and every task, and MJX against the C engine."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training

import bipedrl
from bipedrl import actions, config, encoding, reference
from bipedrl.env import BipedEnv, TaskState
from bipedrl.env_config import PhysicsOptions
from bipedrl.training import _where_done, stage_env

BATCH = 8


def _keys(seed: int = 0) -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(seed), BATCH)


@pytest.mark.parametrize("task", bipedrl.TASKS)
def test_contract_every_task(compiled, task):
    env = compiled.env_for(task)
    state = compiled.reset(task)(_keys())
    size = encoding.size(env.motors)
    assert env.observation_size == size
    assert env.num_actions == 3**env.motors
    assert state.obs.shape == (BATCH, size) and state.obs.dtype == jnp.int8
    goals = np.asarray(state.info["task"].goal)
    expected = env.task.goals.copy()
    expected[:, 2] = np.deg2rad(expected[:, 2])
    assert all(np.isclose(expected, g, atol=1e-6).all(axis=1).any() for g in goals)
    if len(expected) > 1:
        assert len(np.unique(goals.round(5), axis=0)) > 1, "goals must be sampled per episode"
    a = jax.random.randint(jax.random.key(1), (BATCH,), 0, env.num_actions)
    nxt = compiled.step(state, a)
    assert nxt.obs.shape == (BATCH, size) and nxt.obs.dtype == jnp.int8
    for field in ("reward", "done"):
        assert getattr(nxt, field).shape == (BATCH,)
        assert getattr(nxt, field).dtype == jnp.float32
    assert set(nxt.metrics) == set(env.metric_names)
    assert nxt.info["truncation"].shape == (BATCH,)
    np.testing.assert_array_equal(nxt.info["task"].steps, 1)
    obs = np.asarray(nxt.obs)
    m = env.motors
    np.testing.assert_array_equal(obs[:, :m], np.asarray(actions.decode(a, m)))
    assert set(np.unique(obs[:, 10 * m :])) <= {0, 1}


def test_reset_same_key_same_state_and_keys_differ(compiled4):
    r = compiled4.reset("three")
    a, b, c = r(_keys(3)), r(_keys(3)), r(_keys(4))
    np.testing.assert_array_equal(a.info["task"].target, b.info["task"].target)
    assert not np.array_equal(a.info["task"].target, c.info["task"].target)


def test_no_nan_over_500_random_actions(compiled):
    env = compiled.env
    state = compiled.reset("front")(_keys(7))
    reset = compiled.reset("front")
    key = jax.random.key(8)
    for t in range(500):
        key, k_a, k_r = jax.random.split(key, 3)
        a = jax.random.randint(k_a, (BATCH,), 0, env.num_actions)
        state = compiled.step(state, a)
        assert np.isfinite(np.asarray(state.pipeline_state.qpos)).all(), f"NaN at action {t}"
        assert np.isfinite(np.asarray(state.reward)).all()
        fresh = reset(jax.random.split(k_r, BATCH))
        state = _where_done(state.done > 0, fresh, state)
    assert np.all(np.abs(np.asarray(state.reward)) <= 1.0)


def _with_task(state, **changes):
    task: TaskState = state.info["task"]
    return state.replace(info={**state.info, "task": task.replace(**changes)})


def test_timeout_is_a_truncation_and_falls_and_goals_are_terminations(compiled4):
    env = compiled4.env
    hold = jnp.full((BATCH,), actions.hold(env.motors))
    state = compiled4.reset("front")(_keys())
    late = compiled4.step(_with_task(state, steps=jnp.full((BATCH,), 499, jnp.int32)), hold)
    np.testing.assert_array_equal(late.done, 1.0)
    np.testing.assert_array_equal(late.info["truncation"], 1.0)
    np.testing.assert_array_equal(late.reward, -1.0)
    np.testing.assert_array_equal(late.obs[:, -1], 1)

    here = jnp.concatenate(
        [state.pipeline_state.xpos[:, env.spec.torso_id, :2], jnp.zeros((BATCH, 1))], axis=1
    )
    on_goal = _with_task(state, goal=here, goal_counter=jnp.full((BATCH,), 19, jnp.int32))
    won = compiled4.step(on_goal, hold)
    np.testing.assert_array_equal(won.done, 1.0)
    np.testing.assert_array_equal(won.info["truncation"], 0.0)
    np.testing.assert_array_equal(won.reward, 1.0)
    np.testing.assert_array_equal(won.metrics["success"], 1.0)
    np.testing.assert_array_equal(won.metrics["on_goal"], 1.0)
    np.testing.assert_array_equal(late.metrics["on_goal"], 0.0)

    qpos = (
        state.pipeline_state.qpos.at[:, 2]
        .set(0.05)
        .at[:, 3:7]
        .set(jnp.array([0.7071, 0.0, 0.7071, 0.0]))
    )
    lying = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))
    fell = compiled4.step(lying, hold)
    np.testing.assert_array_equal(fell.done, 1.0)
    np.testing.assert_array_equal(fell.metrics["fall"], 1.0)
    np.testing.assert_array_equal(fell.metrics["on_goal"], 0.0)
    np.testing.assert_array_equal(fell.info["truncation"], 0.0)
    np.testing.assert_array_equal(fell.reward, -1.0)


def test_composes_with_brax_training_wrap(compiled4):
    env = compiled4.env_for("front")
    wrapped = training.wrap(env, episode_length=500)
    state = jax.jit(wrapped.reset)(_keys())
    state = jax.jit(wrapped.step)(state, jnp.full((BATCH,), actions.hold(env.motors)))
    assert state.obs.shape == (BATCH, env.observation_size)
    assert "truncation" in state.info


def test_mjx_matches_the_c_engine(compiled):
    """Same controls, same trajectory: MJX against ``mujoco.mj_step`` over 2 s (20 actions).

    Stated tolerance: the torso within 1 mm while the robot is upright. Mild random actions
    (each motor moves with probability 1/2); after a fall the torso's box meets the floor and
    the two engines' box-plane contacts differ, so the comparison stops at a fall.
    """
    env = bipedrl.make_env(compiled.robot, "front", reset_noise=0.0)
    state = jax.jit(jax.vmap(env.reset))(_keys())
    dirs = np.random.default_rng(0).choice([-1, 0, 1], p=[0.25, 0.5, 0.25], size=(20, env.motors))
    seq = np.array([actions.encode(d) for d in dirs])
    ref = reference.rollout(compiled.robot, seq)
    upright = int(np.argmax(ref.fallen)) if ref.fallen.any() else len(seq)
    assert upright >= 15, "the comparison must cover at least 1.5 s"
    err = []
    for t, a in enumerate(seq[:upright]):
        state = compiled.step(state, jnp.full((BATCH,), a, jnp.int32))
        mjx_pos = np.asarray(state.pipeline_state.xpos[0, env.spec.torso_id])
        err.append(np.abs(mjx_pos - ref.torso_pos[t]).max())
    assert max(err) < 1e-3, f"MJX and the C engine differ by {max(err) * 1000:.3f} mm"


def test_bad_names_and_values_raise_clear_errors():
    with pytest.raises(ValueError, match="robot.*biped4"):
        bipedrl.make_env("biped5", "front")
    with pytest.raises(ValueError, match="task.*front"):
        bipedrl.make_env("biped4", "backflip")
    with pytest.raises(ValueError, match="unknown env override.*reach_radius"):
        bipedrl.make_env("biped4", "front", speed=3)
    with pytest.raises(ValueError, match="env.reach_radius"):
        bipedrl.make_env("biped4", "front", reach_radius=-1.0)
    with pytest.raises(ValueError, match="env.goals"):
        bipedrl.make_env("biped4", "custom")


def test_custom_goals_and_rich_observation():
    env = bipedrl.make_env("biped4", "custom", goals=[(0.3, 0.1, 20.0)], observation="rich")
    state = jax.jit(env.reset)(jax.random.key(0))
    np.testing.assert_allclose(state.info["task"].goal, [0.3, 0.1, np.deg2rad(20.0)], rtol=1e-6)
    assert state.obs.shape == (env.observation_size,) == (118,)
    assert state.obs.dtype == jnp.float32


def test_robot_xml_and_public_names():
    assert bipedrl.ROBOTS == ("biped4", "biped6")
    assert set(bipedrl.TASKS) >= {
        "balance",
        "front",
        "far",
        "side",
        "three",
        "front_back",
        "sideways",
        "turn",
    }
    for r in bipedrl.ROBOTS:
        assert bipedrl.robot_xml(r).is_file()
    assert actions.decode(actions.encode([1, -1, 0, 1]), 4).tolist() == [1, -1, 0, 1]


def test_physics_options_reach_the_environment_and_the_config():
    env = bipedrl.make_env("biped4", "front", physics={"substeps": 10, "iterations": 2})
    assert env.cfg.physics == PhysicsOptions(substeps=10, iterations=2)
    assert env.spec.substeps == 10 and env.spec.model.opt.timestep == pytest.approx(0.01)
    assert env.spec.model.opt.iterations == 2 and env.spec.model.opt.ls_iterations == 6
    assert bipedrl.make_env("biped4", "front").spec.substeps == 5
    # `--set env.physics.FIELD=VALUE` goes through the generic override machinery.
    cfg = config.with_overrides(
        config.TrainConfig(), ["env.physics.substeps=10", "env.physics.ls_iterations=3"]
    )
    assert cfg.env.physics == PhysicsOptions(substeps=10, ls_iterations=3)
    assert config.from_json(config.to_json(cfg)) == cfg
    for built in (BipedEnv(cfg.env), stage_env(cfg, cfg.stage_plan()[0])):
        assert built.spec.substeps == 10 and built.spec.model.opt.ls_iterations == 3
    with pytest.raises(ValueError, match=r"env\.physics\.iterations="):
        config.with_overrides(config.TrainConfig(), ["env.physics.iterations=-2"])
    with pytest.raises(ValueError, match=r"env\.physics\.substep\b"):
        config.with_overrides(config.TrainConfig(), ["env.physics.substep=10"])
    # A config saved before the field existed loads with the MJCF's settings.
    old = config.to_dict(config.TrainConfig())
    del old["env"]["physics"]
    assert config.from_dict(old).env.physics == PhysicsOptions()


def test_pushes_kick_the_torso_on_schedule_in_random_directions(compiled4):
    pushed = bipedrl.make_env("biped4", "balance", push_speed=0.5, push_interval=3)
    state = compiled4.reset("balance")(_keys(5))
    task: TaskState = state.info["task"]
    push = jax.jit(jax.vmap(pushed._push))
    # The action after 2 others is the first push: exactly 0.5 m/s more, horizontally.
    kicked = push(state.pipeline_state, task.replace(steps=task.steps + 2))
    dv = np.asarray(kicked.qvel - state.pipeline_state.qvel)
    np.testing.assert_allclose(np.linalg.norm(dv[:, :2], axis=1), 0.5, rtol=1e-5)
    np.testing.assert_array_equal(dv[:, 2:], 0.0)
    angles = np.arctan2(dv[:, 1], dv[:, 0])
    assert np.ptp(angles) > 1.0, "directions must differ between episodes"
    again = push(state.pipeline_state, task.replace(steps=task.steps + 2))
    np.testing.assert_array_equal(again.qvel, kicked.qvel)
    for steps in (0, 1, 3):  # not due: unchanged
        same = push(state.pipeline_state, task.replace(steps=task.steps + steps))
        np.testing.assert_array_equal(same.qvel, state.pipeline_state.qvel)
    # Through `step`: identical to the unpushed robot until the push, then moved by it.
    hold = jnp.full((BATCH,), 40, jnp.int32)
    step = jax.jit(jax.vmap(pushed.step))
    a = b = state
    for t in range(3):
        a, b = step(a, hold), compiled4.step(b, hold)
        moved = np.abs(np.asarray(a.pipeline_state.qpos - b.pipeline_state.qpos)).max()
        assert (moved > 1e-3) if t == 2 else (moved == 0.0), (t, moved)
    with pytest.raises(ValueError, match=r"env\.push_interval"):
        bipedrl.make_env("biped4", "balance", push_interval=0)
    with pytest.raises(ValueError, match=r"env\.push_speed"):
        bipedrl.make_env("biped4", "balance", push_speed=-1.0)
