"""The ``bipedrl`` command line on a tiny biped run: train, eval, plot, and bad input."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from bipedrl import cli

TINY = [
    "--set",
    "loop.total_steps=2000",
    "--set",
    "loop.eval_every=2000",
    "--set",
    "dqn.random_steps=500",
    "--set",
    "loop.eval_episodes=1",
    "--set",
    "loop.eval_mirror=mean",
    "--quiet",
]

#: The mirror and stand rules of each evaluator the tiny run's training built.
TRAINED_RULES: list[str] = []


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from bipedrl import training

    run_dir = tmp_path_factory.mktemp("cli") / "run"
    build = training.judged_q_values

    def spy(env, learner, loop):
        TRAINED_RULES.append(f"{loop.eval_mirror}, stand {loop.eval_stand}")
        return build(env, learner, loop)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(training, "judged_q_values", spy)
        argv = ["train", "--preset", "quick", "--task", "front", "-o", str(run_dir), *TINY]
        assert cli.main(argv) == 0
    return run_dir


def test_train_leaves_a_complete_run(tiny_run):
    for name in ("config.json", "env.json", "metrics.jsonl", "curves.png"):
        assert (tiny_run / name).is_file(), name
    assert (tiny_run / "stage0-front" / "best").is_dir()


def test_eval_prints_the_figures_as_json(tiny_run, capsys):
    capsys.readouterr()
    assert cli.main(["eval", str(tiny_run), "--episodes", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "success_rate",
        "score",
        "fall_rate",
        "timeout_rate",
        "mean_steps_to_goal",
        "energy_per_episode_j",
        "episodes",
    ):
        assert key in out, key
    assert out["episodes"] == 1
    assert -1.0 <= out["score"] <= 1.0
    for key in ("success", "fall"):  # one episode tells little: a wide interval around it
        low, high = out[f"{key}_ci95"]
        assert low <= out[f"{key}_rate"] <= high and high - low > 0.7
    assert out["task"] == "front" and out["goals"] == [[0.25, 0.0, 0.0]]
    assert out["robot"] == "biped4"
    assert out["mirror"] == "mean", "the rule its training evaluations chose it by"
    assert out["networks"] == 1 and out["seed"] == 0
    assert out["stand"] == "off", "no policy.json: the network's actions on the goal too"
    assert TRAINED_RULES == ["mean, stand off"], "training evaluated by loop.eval_mirror"


def test_eval_mirror_and_physics_are_recorded_and_checked(tiny_run, capsys):
    capsys.readouterr()
    argv = ["eval", str(tiny_run), "--episodes", "1", "--mirror", "max", "--json"]
    env_flags = ["--push-speed", "0.25", "--reset-noise", "0.04", "--hold-steps", "25"]
    assert cli.main([*argv, "--physics", "torso_contacts=0,ls_iterations=2", *env_flags]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mirror"] == "max"
    assert out["physics"]["torso_contacts"] is False and out["physics"]["ls_iterations"] == 2
    assert out["push_speed"] == 0.25 and out["reset_noise"] == 0.04
    assert out["goal_hold_steps"] == 25
    trained = json.loads((tiny_run / "config.json").read_text())["env"]
    assert trained["physics"]["torso_contacts"] is True, "not the physics asked"
    assert (trained["push_speed"], trained["reset_noise"]) == (0.0, 0.02)
    assert trained["goal_hold_steps"] == 20
    with pytest.raises(SystemExit) as e:
        cli.main(["eval", str(tiny_run), "--mirror", "sideways"])
    assert e.value.code == 2
    assert "--mirror: invalid choice: 'sideways'" in capsys.readouterr().err


def test_eval_acts_by_the_exported_mirror_rule_unless_told_otherwise(tiny_run, tmp_path, capsys):
    from bipedrl.policy import POLICY_FILE, export_policy

    assert not (export_policy(tiny_run, tmp_path / "own") / POLICY_FILE).exists(), "its config's"
    dest = export_policy(tiny_run, tmp_path / "max", mirror="max")
    assert json.loads((dest / POLICY_FILE).read_text()) == {"mirror": "max"}
    # `bipedrl export` with a member: an ensemble of two networks acting by the rule given.
    figures = tmp_path / "figures.json"
    figures.write_text('{"success_rate": 1.0}')
    ens = tmp_path / "ens"
    argv = ["export", str(tiny_run), str(ens), "--member", str(tiny_run), "--mirror", "max"]
    assert cli.main([*argv, "--figures", str(figures)]) == 0
    assert json.loads((ens / POLICY_FILE).read_text()) == {
        "mirror": "max",
        "ensemble": ["members/1"],
    }
    assert json.loads((ens / "eval.json").read_text()) == {"success_rate": 1.0}
    capsys.readouterr()
    for extra, rule in (([], "max"), (["--mirror", "off"], "off")):
        assert cli.main(["eval", str(ens), "--episodes", "1", "--json", *extra]) == 0
        out = json.loads(capsys.readouterr().out)
        assert (out["mirror"], out["networks"]) == (rule, 2)
    assert cli.main(argv) == 2, "an existing folder is never overwritten"
    assert "ens: exists" in capsys.readouterr().err
    figures.write_text("[1, 2]")
    bad = ["export", str(tiny_run), str(tmp_path / "fig"), "--figures", str(figures)]
    assert cli.main(bad) == 2
    assert "figures.json: must hold a JSON object" in capsys.readouterr().err
    assert not (tmp_path / "fig").exists()
    with pytest.raises(ValueError, match="mirror='sideways' is not allowed"):
        export_policy(tiny_run, tmp_path / "bad", mirror="sideways")
    assert not (tmp_path / "bad").exists()
    (dest / POLICY_FILE).write_text('{"mirror": "both"}')
    assert cli.main(["eval", str(dest), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert POLICY_FILE in err and "off, mean, max, right, left" in err and "both" in err


def test_the_stand_rule_is_exported_loaded_and_overridden(tiny_run, tmp_path, capsys):
    from bipedrl import actions, encoding
    from bipedrl.checkpoint import CheckpointError
    from bipedrl.policy import POLICY_FILE, export_policy, load_policy

    dest = tmp_path / "stand"
    assert cli.main(["export", str(tiny_run), str(dest), "--stand", "hold"]) == 0
    assert json.loads((dest / POLICY_FILE).read_text()) == {"mirror": "mean", "stand": "hold"}
    pol = load_policy(dest)
    assert (pol.stand, pol.mirror) == ("hold", "mean")
    obs = np.zeros((2, pol.observation_size), np.float32)
    last_bit = encoding.offsets(pol.motors)["goal_counter_state"][1] - 1
    obs[1, last_bit] = 1.0  # one action stable on the goal, both soles down
    assert int(pol(obs)[1]) == actions.hold(pol.motors), "Policy.__call__ applies it"
    capsys.readouterr()
    assert cli.main(["eval", str(dest), "--episodes", "1", "--json", "--stand", "off"]) == 0
    assert json.loads(capsys.readouterr().out)["stand"] == "off", "the flag overrides the file"
    # A run chosen under loop.eval_stand=hold acts by it unless its policy.json says otherwise.
    held = tmp_path / "held"
    shutil.copytree(tiny_run, held)
    cfg = json.loads((held / "config.json").read_text())
    cfg["loop"]["eval_stand"] = "hold"
    (held / "config.json").write_text(json.dumps(cfg))
    assert load_policy(held).stand == "hold"
    assert not (export_policy(held, tmp_path / "held_own") / POLICY_FILE).exists(), "its config's"
    off = export_policy(held, tmp_path / "held_off", stand="off")
    assert json.loads((off / POLICY_FILE).read_text()) == {"mirror": "mean", "stand": "off"}
    assert load_policy(off).stand == "off"
    (dest / POLICY_FILE).write_text('{"mirror": "off", "stand": "sit"}')
    with pytest.raises(CheckpointError, match=r'"stand": one of off, hold, still.*sit'):
        load_policy(dest)
    with pytest.raises(ValueError, match="stand='sit' is not allowed"):
        dataclasses.replace(pol, stand="sit")


def test_plot_writes_a_png(tiny_run, tmp_path):
    out = tmp_path / "c.png"
    assert cli.main(["plot", str(tiny_run), str(tiny_run), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--set", "dqn.gamma=2"], "dqn.gamma"),
        (["train", "--set", "dqn.nonsense=1"], "dqn.nonsense"),
        (["train", "--set", "novalue"], "novalue"),
        (["eval", "/nonexistent/run"], "no config.json"),
        (["eval", "biped4/front", "--physics", "soles=round"], "--physics"),
        (["eval", "biped4/front", "--push-speed", "-1"], "--push-speed: env.push_speed"),
        (["eval", "biped4/front", "--reset-noise", "0.9"], "--reset-noise: env.reset_noise"),
        (["eval", "biped4/front", "--hold-steps", "32"], "--hold-steps: env.goal_hold_steps"),
    ],
)
def test_bad_input_exits_non_zero_with_a_clear_message(argv, message, capsys, tmp_path):
    assert cli.main([*argv, *(["-o", str(tmp_path / "r")] if argv[0] == "train" else [])]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_existing_run_is_refused_and_untouched(tiny_run, capsys):
    before = (tiny_run / "metrics.jsonl").read_bytes()
    assert cli.main(["train", "--preset", "quick", "-o", str(tiny_run), *TINY]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (tiny_run / "metrics.jsonl").read_bytes() == before


def test_malformed_goals(tiny_run, capsys):
    assert cli.main(["eval", str(tiny_run), "--goals", "1,2;3"]) == 2
    assert "x,y,heading_deg" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "goals", "heading_checked"),
    [
        ([], [[0.25, 0.0, 0.0]], False),
        (["--goals", "0.3,0.1,0; 0.2,0,0"], [[0.3, 0.1, 0.0], [0.2, 0.0, 0.0]], False),
        (["--task", "custom", "--goals", "0.3,0.1,0"], [[0.3, 0.1, 0.0]], True),
        (["--task", "turn", "--goals", "0,0,45"], [[0.0, 0.0, 45.0]], True),
        (["--goals", "-0.5,0,0;0.5,0,0"], [[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]], False),
        (["--goals", "-.5,0,0"], [[-0.5, 0.0, 0.0]], False),
    ],
)
def test_goals_replace_the_tasks_goals_and_keep_its_success_rule(
    tiny_run, extra, goals, heading_checked
):
    args = cli._parse(["eval", str(tiny_run), *extra])
    _, env = cli._policy_and_env(args)
    np.testing.assert_allclose(env.task.goals, goals, atol=1e-6)
    assert env.task.check_heading is heading_checked


@pytest.mark.parametrize(
    ("extra", "goals"),
    [
        ([], [[0.4, 0.1, 0.0]]),
        (["--goals", "0.3,0,0"], [[0.3, 0.0, 0.0]]),
        (["--task", "far"], [[1.0, 0.0, 0.0]]),
    ],
)
def test_a_run_trained_on_its_own_goals_is_evaluated_on_them(tiny_run, tmp_path, extra, goals):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["env"]["goals"] = [[0.4, 0.1, 0.0]]
    (run / "config.json").write_text(json.dumps(cfg))
    _, env = cli._policy_and_env(cli._parser().parse_args(["eval", str(run), *extra]))
    np.testing.assert_allclose(env.task.goals, goals, atol=1e-6)


def test_goals_for_a_task_without_goals_are_refused(tiny_run, capsys):
    assert cli.main(["eval", str(tiny_run), "--task", "balance", "--goals", "0.3,0,0"]) == 2
    assert "--task custom" in capsys.readouterr().err


def test_parse_goals():
    assert cli.parse_goals("0.3,0.1,20; -1,0,0") == ((0.3, 0.1, 20.0), (-1.0, 0.0, 0.0))


def test_render_writes_a_gif_of_a_trained_run(tiny_run, tmp_path):
    out = tmp_path / "front.gif"
    argv = [
        "render",
        str(tiny_run),
        "-o",
        str(out),
        "--episodes",
        "1",
        "--max-steps",
        "4",
        "--size",
        "64x48",
        "--quiet",
    ]
    assert cli.main(argv) == 0
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_bench_quick_runs_and_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    argv = ["bench", "--quick", "--robots", "biped4", "--out", str(out)]
    assert cli.main([*argv, "--physics", "ls_iterations=2,torso_contacts=0"]) == 0
    result = json.loads(out.read_text())
    assert result["mjx"] and result["c"]
    (c,) = result["c"]
    assert c["c_single_control_steps_per_s"] == max(c["c_single_runs"]) > 0
    assert c["c_rollout_control_steps_per_s"] == max(c["c_rollout_runs"]) > 0
    assert result["physics"]["torso_contacts"] is False and result["mjx"][0]["ls_iterations"] == 2
    # XLA's buffer assignment: the timed rollout holds at least its robots' states.
    (row,) = result["mjx"]
    assert row["state_bytes_per_env"] > 1000
    assert row["env_device_bytes"] >= row["num_envs"] * row["state_bytes_per_env"]
    assert row["physics_device_bytes"] > 0 and result["failed"] == []
    # A bad setting is refused before anything runs, and the earlier results stay.
    assert cli.main([*argv, "--physics", "soles=boxes"]) == 2
    assert "env.physics.soles='boxes'" in capsys.readouterr().err
    assert json.loads(out.read_text()) == result


def test_train_joins_a_multi_process_run_through_jax_distributed(monkeypatch, tmp_path):
    import jax

    seen = {}

    def initialize(**kwargs):
        seen.update(kwargs)
        raise ValueError("stopped after initialize")

    monkeypatch.setattr(jax.distributed, "initialize", initialize)
    argv = ["train", "--preset", "quick", "-o", str(tmp_path / "run")]
    flags = ["--coordinator", "host0:1234", "--num-processes", "2", "--process-id", "1"]
    assert cli.main([*argv, *flags]) == 2
    assert seen == {"coordinator_address": "host0:1234", "num_processes": 2, "process_id": 1}
    seen.clear()
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "host1:99")
    monkeypatch.setenv("JAX_NUM_PROCESSES", "4")
    monkeypatch.setenv("JAX_PROCESS_ID", "3")
    assert cli.main(argv) == 2
    assert seen == {"coordinator_address": "host1:99", "num_processes": 4, "process_id": 3}
    assert not (tmp_path / "run").exists(), "nothing written before the runtime is up"
