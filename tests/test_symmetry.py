"""The left-right mirror: derived from the MJCF, exact on the physics, applied by the trainer."""

from __future__ import annotations

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import bipedrl
from bipedrl import actions, config, distributed, dqn, encoding, replay, robots, symmetry, training

from .conftest import BATCH
from .toy_env import ChainEnv

#: A goal ahead and to the left, facing left, and its mirror image.
GOALS = ((0.2, 0.1, 30.0), (0.2, -0.1, -30.0))
#: The binary-state ``turn`` policy shipped until session 16, which learned right turns only
#: (docs/results.md); kept with its data as a policy folder.
RIGHT_TURNER = (
    pathlib.Path(__file__).parents[1] / "docs/data/2026-12-15-h100/biped4-turn-absorbing-policy"
)


def _mirror(robot: str) -> symmetry.Mirror:
    spec = robots.load(robot)
    return symmetry.motor_mirror(spec.model, robot)


def test_biped4_motors_mirror_onto_the_other_leg_with_reversed_sign():
    m = _mirror("biped4")
    # Motor order: r_hip_yaw, r_ankle_roll, l_hip_yaw, l_ankle_roll; yaw and roll reverse.
    np.testing.assert_array_equal(m.partner, [2, 3, 0, 1])
    np.testing.assert_array_equal(m.sign, [-1, -1, -1, -1])
    right_yaw_up = actions.encode([1, 0, 0, 0])
    assert m.actions[right_yaw_up] == actions.encode([0, 0, -1, 0])
    assert m.actions[actions.hold(4)] == actions.hold(4)


@pytest.mark.parametrize("robot", bipedrl.ROBOTS)
def test_the_action_mirror_is_a_permutation_and_its_own_inverse(robot):
    m = _mirror(robot)
    n = actions.num_actions(robots.load(robot).motors)
    np.testing.assert_array_equal(np.sort(m.actions), np.arange(n))
    np.testing.assert_array_equal(m.actions[m.actions], np.arange(n))


@pytest.mark.parametrize(
    ("edit", "what"),
    [
        (('name="l_hip" pos="0 0.045', 'name="l_hip" pos="0 0.05'), "bodies"),
        (
            (
                '<geom name="l_sole0" class="collide" type="sphere" size="0.006"',
                '<geom name="l_sole0" class="collide" type="sphere" size="0.007"',
            ),
            "geoms",
        ),
        (
            ('name="l_hip_yaw" type="hinge"', 'name="l_hip_yaw" pos="0 0.01 0" type="hinge"'),
            "joint has no mirror",
        ),
        (
            (
                'name="l_ankle_roll" type="hinge" axis="1 0 0"',
                'name="l_ankle_roll" type="hinge" axis="0 1 0"',
            ),
            "joint has no mirror",
        ),
        (
            (
                'name="l_ankle_roll" type="hinge" axis="1 0 0" range="-0.5 0.5"',
                'name="l_ankle_roll" type="hinge" axis="1 0 0" range="-0.5 0.4"',
            ),
            "joint, control or force ranges",
        ),
        (
            ('name="l_hip_yaw" type="hinge"', 'name="l_hip_yaw" damping="5" type="hinge"'),
            "damping",
        ),
        (
            ('<position name="l_ankle_roll" joint', '<position name="l_ankle_roll" kp="300" joint'),
            "gains",
        ),
        (
            ('<site name="left_foot" pos="0 0 -0.025"', '<site name="left_foot" pos="0 0 -0.02"'),
            "sites",
        ),
        (
            (
                '<geom name="l_sole0" class="collide"',
                '<geom name="l_sole0" class="collide" friction="0.5 0.02 0.001"',
            ),
            "friction",
        ),
        (
            ('<geom name="l_foot" type="box"', '<geom name="l_foot" euler="0 0 0.5" type="box"'),
            "frames",
        ),
    ],
)
def test_an_asymmetric_robot_is_refused(edit, what):
    xml = robots.robot_xml("biped4")
    text = xml.read_text()
    assert edit[0] in text
    model = mujoco.MjModel.from_xml_string(text.replace(*edit))
    with pytest.raises(ValueError, match=f"'lopsided' is not left-right symmetric: .*{what}"):
        symmetry.motor_mirror(model, "lopsided")


def test_flag_fields_mirror_as_documented():
    m = _mirror("biped4")
    q = encoding.Quantities(
        prev_dirs=jnp.zeros((encoding.HISTORY, 4), jnp.int32).at[0].set(jnp.array([1, 0, 0, -1])),
        dist_m=0.22,
        angle_deg=90.0,
        tilt_x_deg=3.0,
        tilt_y_deg=7.0,
        feet_sep_m=0.1,
        right_ahead_m=0.03,
        sole_height_m=jnp.array([0.05, 0.0]),
        goal_counter=3,
        steps=17,
        terminal=False,
    )
    mirrored = q._replace(
        prev_dirs=q.prev_dirs.at[0].set(jnp.array([0, 1, -1, 0])),
        angle_deg=270.0,
        tilt_y_deg=-7.0,
        right_ahead_m=-0.03,
        sole_height_m=jnp.array([0.0, 0.05]),
    )
    flags = encoding.encode(q, 0.012)
    np.testing.assert_array_equal(symmetry.mirror_flags(flags, m), encoding.encode(mirrored, 0.012))
    straight = encoding.encode(q._replace(angle_deg=0.0), 0.012)
    np.testing.assert_array_equal(
        symmetry.mirror_flags(straight, m)[40 + 4 : 40 + 13], encoding.angle_flag(0.0)
    )


def test_mirrored_actions_from_mirrored_starts_give_mirrored_states(compiled):
    """The physics check: the mirror image of a trajectory is the trajectory of the mirrored
    actions toward the mirrored goal, flag for flag, with the same rewards."""
    env = bipedrl.make_env(compiled.robot, "custom", goals=GOALS, reset_noise=0.0)
    m = symmetry.motor_mirror(env.spec.model, compiled.robot)
    half = BATCH // 2
    goal = jnp.array([0] * half + [1] * half)
    state = jax.jit(jax.vmap(env.reset_with_goal))(jax.random.split(jax.random.key(0), BATCH), goal)
    rng = np.random.default_rng(1)
    for _ in range(12):
        a = rng.integers(0, env.num_actions, half)
        state = compiled.step(state, jnp.asarray(np.concatenate([a, m.actions[a]]), jnp.int32))
        differ = np.asarray(symmetry.mirror_obs(state.obs[:half], m) != state.obs[half:])
        # MJX is not bit-exact under reflection: allow a flag on a rounding edge per robot.
        assert differ.sum(axis=1).max() <= 1, np.argwhere(differ)
        np.testing.assert_allclose(state.reward[:half], state.reward[half:], atol=1e-3)
        np.testing.assert_array_equal(state.done[:half], state.done[half:])
    assert not np.asarray(state.done).all()


def test_the_rich_observation_mirrors_too():
    env = bipedrl.make_env("biped4", "custom", goals=GOALS, reset_noise=0.0, observation="rich")
    m = symmetry.motor_mirror(env.spec.model, "biped4")
    state = jax.jit(jax.vmap(env.reset_with_goal))(
        jax.random.split(jax.random.key(0), 2), jnp.array([0, 1])
    )
    step = jax.jit(jax.vmap(env.step))
    rng = np.random.default_rng(2)
    for _ in range(8):
        a = int(rng.integers(0, env.num_actions))
        state = step(state, jnp.array([a, m.actions[a]], jnp.int32))
    n = encoding.size(4)
    mirrored = np.asarray(symmetry.mirror_obs(state.obs[:1], m))[0]
    assert (mirrored[:n] != state.obs[1, :n]).sum() <= 1
    np.testing.assert_allclose(mirrored[n:], state.obs[1, n:], atol=5e-3)
    assert np.abs(state.obs[0, n:] - state.obs[1, n:]).max() > 0.01  # the two sides differ


def test_mirror_batch_flips_about_half_and_keeps_rewards():
    m = _mirror("biped4")
    rng = np.random.default_rng(0)
    b = 256
    obs = jnp.asarray(rng.integers(0, 2, (b, encoding.size(4))), jnp.int8)
    batch = replay.Batch(
        obs=obs,
        action=jnp.asarray(rng.integers(0, 81, b), jnp.int32),
        reward=jnp.asarray(rng.normal(size=b), jnp.float32),
        discount=jnp.full((b,), 0.99, jnp.float32),
        next_obs=obs[::-1],
    )
    out = symmetry.mirror_batch(batch, jax.random.key(0), m)
    flipped = np.asarray(out.action != batch.action) | np.asarray(
        (out.obs != batch.obs).any(axis=1)
    )
    assert 0.35 < flipped.mean() < 0.65
    np.testing.assert_array_equal(out.obs[flipped], symmetry.mirror_obs(batch.obs[flipped], m))
    np.testing.assert_array_equal(
        out.next_obs[flipped], symmetry.mirror_obs(batch.next_obs[flipped], m)
    )
    np.testing.assert_array_equal(out.action[flipped], m.actions[np.asarray(batch.action)][flipped])
    np.testing.assert_array_equal(out.obs[~flipped], batch.obs[~flipped])
    np.testing.assert_array_equal(out.next_obs[~flipped], batch.next_obs[~flipped])
    np.testing.assert_array_equal(out.action[~flipped], batch.action[~flipped])
    np.testing.assert_array_equal(out.reward, batch.reward)
    np.testing.assert_array_equal(out.discount, batch.discount)


def _tiny(mirror: bool) -> config.TrainConfig:
    cfg = config.TrainConfig()
    return dataclasses.replace(
        cfg,
        dqn=dataclasses.replace(cfg.dqn, hidden=(16,), batch_size=8, random_steps=0, mirror=mirror),
        replay=config.ReplayConfig(capacity=64),
        loop=dataclasses.replace(cfg.loop, num_envs=8, chunk_steps=2),
    )


@pytest.mark.parametrize("mirror", [True, False])
def test_the_trainer_mirrors_its_samples_only_when_asked(mirror, monkeypatch):
    calls = []
    real = symmetry.mirror_batch
    monkeypatch.setattr(symmetry, "mirror_batch", lambda *a: calls.append(1) or real(*a))
    cfg = _tiny(mirror)
    env = bipedrl.make_env("biped4", "front")
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], teacher=False)
    key = jax.random.PRNGKey(0)
    state = jax.eval_shape(lambda: training.init_state(env, learner, cfg, key))
    jax.eval_shape(chunk.run, state, jnp.zeros(()))
    assert bool(calls) == mirror


@pytest.mark.parametrize("act_mirror", [True, False])
def test_the_robots_act_by_the_mirror_rule_only_when_asked(act_mirror, monkeypatch):
    """With ``loop.act_mirror`` the chunk builds the evaluations' symmetric values for the
    learner and the teacher to act by; without it the robots act by the network alone."""
    rules = []
    real = symmetry.symmetric_q
    monkeypatch.setattr(symmetry, "symmetric_q", lambda q, m, r: rules.append(r) or real(q, m, r))
    cfg = _tiny(True)
    loop = dataclasses.replace(cfg.loop, eval_mirror="mean", act_mirror=act_mirror)
    cfg = dataclasses.replace(cfg, loop=loop)
    env = bipedrl.make_env("biped4", "front")
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors, axis_name=distributed.AXIS)
    chunk = training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], teacher=True)
    key = jax.random.PRNGKey(0)
    state = jax.eval_shape(lambda: training.init_state(env, learner, cfg, key))
    jax.eval_shape(chunk.run, state, state.learner.params.online)
    assert rules == (["mean"] if act_mirror else [])


def test_acting_by_the_mirror_rule_is_epsilon_greedy_on_its_values(turn_states):
    cfg = _tiny(True)
    env = bipedrl.make_env("biped4", "turn")
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors)
    params = learner.init(jax.random.key(1), turn_states[:1]).params.online
    loop = dataclasses.replace(cfg.loop, eval_mirror="mean", act_mirror=True)
    act = jax.jit(training.behaviour(env, learner, loop))
    key = jax.random.key(2)
    sym = symmetry.symmetric_q(learner.q_values, _mirror("biped4"), "mean")
    greedy = np.asarray(jnp.argmax(sym(params, turn_states), axis=-1))
    np.testing.assert_array_equal(act(params, turn_states, key, 0.0), greedy)
    alone = np.asarray(learner.greedy(params, turn_states))
    assert (alone != greedy).any(), "a random network is not its own mirror image"
    random = np.asarray(act(params, turn_states, key, 1.0))
    assert (random != greedy).mean() > 0.9 and random.min() >= 0 and random.max() < 81
    off = dataclasses.replace(loop, act_mirror=False)
    assert training.behaviour(env, learner, off) is learner.act


def test_mirror_needs_a_biped():
    cfg = _tiny(True)
    env = ChainEnv(4)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    with pytest.raises(ValueError, match="dqn.mirror=true needs a biped environment"):
        training.make_chunk(env, learner, cfg, cfg.stage_plan()[0], teacher=False)


@pytest.fixture(scope="module")
def turn_states(compiled4):
    """Observations of biped4 turning under random actions: 8 robots x 6 steps."""
    state = compiled4.reset("turn")(jax.random.split(jax.random.key(3), BATCH))
    rng = np.random.default_rng(3)
    seen = []
    for _ in range(6):
        state = compiled4.step(state, jnp.asarray(rng.integers(0, 81, BATCH), jnp.int32))
        seen.append(state.obs)
    return jnp.concatenate(seen)


@pytest.mark.parametrize("rule", ["mean", "max", "right"])
def test_a_mirrored_policy_acts_as_its_own_mirror_image(turn_states, rule):
    """With ``mean``, ``max`` or ``right`` the policy is equivariant: mirror the state, and it
    plays the mirrored action (jitted, as ``bipedrl render`` runs it); ``right`` wherever the
    goal is off the robot's axis. The policy alone is not (it turns right only)."""
    m = _mirror("biped4")
    plain = bipedrl.load_policy(RIGHT_TURNER)
    sym = jax.jit(dataclasses.replace(plain, mirror=rule))  # builds its mirror while tracing
    flipped = symmetry.mirror_obs(turn_states, m)
    # A state that is its own mirror image ties an action with its mirror (lower index wins).
    asym = np.asarray((flipped != turn_states).any(axis=1))
    if rule == "right":
        asym = asym & (np.asarray(symmetry.goal_side(turn_states, 4)) != 0)
    assert asym.sum() > 40
    acts, acts_flipped = np.asarray(sym(turn_states)), np.asarray(sym(flipped))
    np.testing.assert_array_equal(acts_flipped[asym], m.actions[acts][asym])
    assert (np.asarray(plain(flipped)) != m.actions[np.asarray(plain(turn_states))]).any()


def test_goal_side_reads_the_goal_angle_flag():
    o = encoding.offsets(4)["angle_away_from_goal_flag"]
    obs = np.zeros((5, encoding.size(4)), np.int8)
    obs[:, o[0] : o[1]] = np.asarray(encoding.binary(jnp.asarray([0, 1, 179, 180, 359]), 9))
    np.testing.assert_array_equal(symmetry.goal_side(jnp.asarray(obs), 4), [0, 1, 1, 0, -1])
    flipped = symmetry.mirror_obs(jnp.asarray(obs), _mirror("biped4"))
    np.testing.assert_array_equal(symmetry.goal_side(flipped, 4), [0, -1, -1, 0, 1])


def test_symmetric_q_combines_the_two_views(turn_states):
    m = _mirror("biped4")
    w = jnp.asarray(np.random.default_rng(0).normal(size=(turn_states.shape[1], 81)), jnp.float32)
    q = lambda p, obs: obs.astype(jnp.float32) @ w  # noqa: E731
    mirrored = q(None, symmetry.mirror_obs(turn_states, m))[:, m.actions]
    np.testing.assert_allclose(
        symmetry.symmetric_q(q, m, "max")(None, turn_states),
        np.maximum(q(None, turn_states), mirrored),
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        symmetry.symmetric_q(q, m, "mean")(None, turn_states),
        0.5 * (q(None, turn_states) + mirrored),
        rtol=1e-6,
    )
    side = np.asarray(symmetry.goal_side(turn_states, 4))
    assert (side == 1).any() and (side == -1).any()
    for rule, other in (("right", 1), ("left", -1)):
        np.testing.assert_allclose(
            symmetry.symmetric_q(q, m, rule)(None, turn_states),
            np.where((side == other)[:, None], mirrored, q(None, turn_states)),
            rtol=1e-6,
        )
    assert symmetry.symmetric_q(q, m, "off") is q
    with pytest.raises(ValueError, match="mirror rule='both' is not allowed"):
        symmetry.symmetric_q(q, m, "both")
