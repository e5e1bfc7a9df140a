"""The Gymnasium interface: Gymnasium's own checker on one environment, and registration."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from bipedrl import gym as bgym  # noqa: E402


@pytest.fixture(scope="module")
def env():
    env = gymnasium.make("bipedrl/Biped4-Front-v0", render_mode="rgb_array", width=64, height=48)
    yield env
    env.close()


def test_env_checker_passes(env):
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=False)


def test_make_step_and_render(env):
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.int8 and env.observation_space.contains(obs)
    np.testing.assert_allclose(info["goal"], [0.25, 0.0, 0.0], atol=1e-6)
    assert env.action_space.n == 81
    obs, reward, terminated, truncated, info = env.step(40)
    assert isinstance(terminated, bool)
    assert isinstance(reward, float) and not truncated
    assert set(bgym.INFO_KEYS) <= set(info)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.std() > 5


def test_every_robot_and_task_is_registered():
    assert "bipedrl/Biped6-FrontBack-v0" in bgym.ENV_IDS
    assert all(i in gymnasium.registry for i in bgym.ENV_IDS)
    assert bgym.env_id("biped4", "front") == "bipedrl/Biped4-Front-v0"
