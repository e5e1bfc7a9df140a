"""Videos: a few tiny frames of a freshly initialised policy, drawn off-screen on the CPU."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bipedrl
from bipedrl import cli, config, dqn, render

ACTIONS = 6
WIDTH, HEIGHT = 64, 48


def fresh_policy(env: bipedrl.BipedEnv) -> bipedrl.Policy:
    """A :class:`bipedrl.Policy` with untrained parameters (no training needed)."""
    cfg = config.preset("quick")
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors)
    obs = jnp.zeros((1, env.observation_size))
    params = learner.init(jax.random.PRNGKey(0), obs).params.online
    return bipedrl.Policy(
        params=params,
        config=cfg,
        stage=0,
        task=env.cfg.task,
        num_actions=env.num_actions,
        motors=env.motors,
        observation_size=env.observation_size,
        meta={},
    )


@pytest.fixture(scope="module")
def rendered():
    env = bipedrl.make_env("biped4", "front")
    frames, episodes = render.render_policy(
        env, fresh_policy(env), width=WIDTH, height=HEIGHT, max_steps=ACTIONS
    )
    return frames, episodes


def test_frames_are_drawn_and_change(rendered):
    frames, (episode,) = rendered
    assert frames.dtype == np.uint8
    assert frames.shape == (len(episode.qpos), HEIGHT, WIDTH, 3)
    assert 2 <= len(frames) <= ACTIONS + 1
    assert all(f.std() > 5 for f in frames), "a blank frame"
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5


def test_episode_record(rendered):
    _, (episode,) = rendered
    assert episode.qpos.shape[0] == episode.torso_xy.shape[0]
    np.testing.assert_allclose(episode.goal, [0.25, 0.0, 0.0], atol=1e-6)


def test_gif_round_trip(rendered, tmp_path):
    import imageio.v3 as iio

    frames, _ = rendered
    path = render.write_video(tmp_path / "v.gif", frames)
    assert iio.imread(path, index=None).shape[0] == len(frames)


def test_mp4(rendered, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    frames, _ = rendered
    path = render.write_video(tmp_path / "v.mp4", frames)
    assert path.stat().st_size > 0


def test_bad_video_name(rendered, tmp_path):
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        render.write_video(tmp_path / "v.avi", rendered[0])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--size", "64by48"], "WIDTHxHEIGHT"),
        (["-o", "v.avi"], ".mp4 or .gif"),
        (["--max-steps", "0"], "--max-steps"),
    ],
)
def test_cli_bad_input(argv, message, capsys):
    args = ["render", "/nonexistent/run", "-o", "v.gif", *argv]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_parse_size():
    assert cli.parse_size("640x480") == (640, 480)


def test_a_named_backend_that_cannot_work_is_refused_before_any_rollout(monkeypatch):
    """MUJOCO_GL=osmesa without the library: a message naming it, not an OpenGL traceback."""
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(render, "_backend_works", lambda backend: False)
    monkeypatch.setattr(render, "make_rollout", lambda *a: pytest.fail("rolled out first"))
    render.select_gl_backend.cache_clear()
    try:
        env = bipedrl.make_env("biped4", "front")
        with pytest.raises(RuntimeError, match="MUJOCO_GL=osmesa.*libosmesa6"):
            render.render_policy(env, fresh_policy(env), width=WIDTH, height=HEIGHT)
    finally:
        render.select_gl_backend.cache_clear()
