"""The trainer on a chain MDP it was not written for: it learns, compiles once, is
deterministic per seed, checkpoints the best only when better, resumes, and refuses bad runs."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedrl import checkpoint, config, distributed, dqn, evaluate, load_policy, replay, training
from bipedrl.env import make_env
from bipedrl.policy import POLICY_FILE, export_policy
from bipedrl.runlog import RunLogger

from .toy_env import ChainEnv, GoalOutcomeEnv

CHAIN = 8


def _cfg(seed: int = 0, total: int = 8000, **loop) -> config.TrainConfig:
    return config.TrainConfig(
        dqn=config.DQNConfig(
            hidden=(32, 32),
            learning_rate=3e-3,
            batch_size=64,
            target_period=50,
            epsilon_decay_steps=3000,
            random_steps=500,
        ),
        replay=config.ReplayConfig(capacity=4000),
        loop=config.LoopConfig(
            num_envs=8,
            total_steps=total,
            chunk_steps=50,
            eval_every=2000,
            eval_episodes=4,
            seed=seed,
            **loop,
        ),
    )


def _rows(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _evals(run_dir):
    keep = lambda k: k.startswith("eval/") and k != "eval/seconds"  # noqa: E731
    return [{k: v for k, v in r.items() if keep(k)} for r in _rows(run_dir) if "eval/score" in r]


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("chain") / "run"
    results = training.train(_cfg(), run_dir, env=ChainEnv(CHAIN), progress=False)
    return run_dir, results


def test_learns_the_chain_to_the_optimal_greedy_return(chain_run):
    run_dir, results = chain_run
    assert results[0].best["eval/success_rate"] == 1.0
    last = _evals(run_dir)[-1]
    assert last["eval/success_rate"] == 1.0
    assert last["eval/mean_steps_to_goal"] == CHAIN - 1, "the greedy policy takes the shortest path"
    assert last["eval/score"] == pytest.approx(1.0)


def test_run_directory_is_complete(chain_run):
    run_dir, _ = chain_run
    for name in ("config.json", "env.json", "metrics.jsonl", "curves.png", "tb"):
        assert (run_dir / name).exists(), name
    stage = run_dir / "stage0-front"
    assert (stage / "best").is_dir() and (stage / "latest").is_dir()
    assert config.from_json((run_dir / "config.json").read_text()) == _cfg()


def test_best_is_replaced_only_when_the_score_is_higher(chain_run):
    run_dir, results = chain_run
    evals = _evals(run_dir)
    scores = [e["eval/score"] for e in evals]
    first_max = int(np.argmax(scores))
    assert results[0].best["eval/score"] == max(scores)
    assert results[0].best["transitions"] == 2000 * (first_max + 1)
    marked = [i for i, e in enumerate(evals) if e.get("eval/new_best")]
    running = [i for i, s in enumerate(scores) if s > max(scores[:i], default=-np.inf)]
    assert marked == running


def _scripted_evaluator(scores):
    """An evaluator whose score is looked up by its key's bytes; it records the keys seen."""
    seen = []

    def run(params, key):
        del params
        seen.append(np.asarray(key).tobytes())
        score = scores[seen[-1]]
        return {"score": score, "success_rate": score, "fall_rate": 1.0 - score}

    return run, seen


def test_judge_confirms_a_new_best_on_fresh_episodes_and_keeps_the_mean():
    key = jax.random.PRNGKey(3)
    first, again = np.asarray(key).tobytes(), np.asarray(jax.random.fold_in(key, 1)).tobytes()
    run, seen = _scripted_evaluator({first: 0.5, again: 0.2})
    # Without confirmation the first figures decide.
    assert training.judge(run, None, key, 0.4)[1] == 0.5
    assert training.judge(run, None, key, 0.5)[1] is None, "equal is not better"
    assert seen == [first, first]
    # With it, a lucky first look (0.5, then 0.2: mean 0.35 < 0.4) is turned down ...
    seen.clear()
    ev, score = training.judge(run, None, key, 0.4, confirm=True)
    assert score is None and seen == [first, again]
    assert ev["confirm_score"] == 0.2 and ev["confirm_fall_rate"] == 0.8
    assert ev["confirmed_score"] == pytest.approx(0.35) and ev["score"] == 0.5
    # ... a mean above the best is kept, as the mean; the first evaluation always is.
    assert training.judge(run, None, key, 0.3, confirm=True)[1] == pytest.approx(0.35)
    assert training.judge(run, None, key, None, confirm=True)[1] == pytest.approx(0.35)
    # An evaluation that does not beat the best costs no second one.
    seen.clear()
    assert training.judge(run, None, key, 0.6, confirm=True) == (
        {"score": 0.5, "success_rate": 0.5, "fall_rate": 0.5},
        None,
    )
    assert seen == [first]


def test_the_loop_confirms_each_new_best_when_told(tmp_path):
    cfg = _cfg(total=4000)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, eval_confirm=True))
    results = training.train(cfg, tmp_path / "run", env=ChainEnv(CHAIN), progress=False)
    evals = _evals(tmp_path / "run")
    assert [bool(e.get("eval/new_best")) for e in evals] == [
        "eval/confirm_score" in e for e in evals
    ] and evals[0]["eval/new_best"], "a second look exactly where the first beat the best"
    best = results[0].best
    # The chain is deterministic: both looks agree, and the best keeps their mean.
    assert best["eval/confirm_score"] == best["eval/score"] == best["eval/confirmed_score"]


def test_evaluations_mirror_only_a_biped():
    learner = dqn.make_learner(_cfg().dqn, 3, 0)
    assert training.eval_q_values(ChainEnv(CHAIN), learner, "off") is learner.q_values
    with pytest.raises(ValueError, match="loop.eval_mirror=mean needs a biped environment"):
        training.eval_q_values(ChainEnv(CHAIN), learner, "mean")


def test_the_teachers_actions_for_the_margin_follow_its_mirror_and_stand_rules():
    """:func:`training.teacher_actions` is the greedy action of the policy a run is judged
    by: the network alone under ``off``, otherwise the mirror rule's (and the stand rule's),
    which on a biped differ from the network's own on some states."""
    env = make_env("biped4", "front")
    learner = dqn.make_learner(
        dataclasses.replace(_cfg().dqn, hidden=(16,)), env.num_actions, env.motors
    )
    obs = jnp.asarray(
        np.random.default_rng(0).integers(-1, 2, (256, env.observation_size)), jnp.int8
    )
    params = learner.init(jax.random.key(3), obs).params.online
    off = dataclasses.replace(_cfg().loop, eval_mirror="off", eval_stand="off")
    raw = training.teacher_actions(env, learner, off)(params, obs)
    np.testing.assert_array_equal(raw, learner.greedy(params, obs))
    for rules in ({"eval_mirror": "mean"}, {"eval_mirror": "mean", "eval_stand": "hold"}):
        loop = dataclasses.replace(off, **rules)
        taught = training.teacher_actions(env, learner, loop)(params, obs)
        assert taught.shape == (256,) and taught.dtype == jnp.int32
        judged = training.judged_q_values(env, learner, loop)(params, obs)
        np.testing.assert_array_equal(taught, jnp.argmax(judged, axis=-1))
        assert bool(jnp.any(taught != raw)), f"{rules} acts as the network alone"
    # Of two stacked networks (an ensemble teacher): the greedy action of their mean values.
    other = learner.init(jax.random.key(4), obs).params.online
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), params, other)
    mean = (learner.q_values(params, obs) + learner.q_values(other, obs)) / 2
    taught = training.teacher_actions(env, learner, off, networks=2)(both, obs)
    np.testing.assert_array_equal(taught, jnp.argmax(mean, axis=-1))
    assert bool(jnp.any(taught != raw)), "two networks teach as the first alone"


def test_evaluations_stand_by_loop_eval_stand_only_on_a_biped():
    loop = dataclasses.replace(_cfg().loop, eval_stand="hold")
    learner = dqn.make_learner(_cfg().dqn, 3, 0)
    with pytest.raises(ValueError, match="loop.eval_stand='hold': .*no motors"):
        training.judged_q_values(ChainEnv(CHAIN), learner, loop)
    off = dataclasses.replace(loop, eval_stand="off")
    assert training.judged_q_values(ChainEnv(CHAIN), learner, off) is learner.q_values
    with pytest.raises(ValueError, match="loop.eval_stand='sit' is not allowed"):
        dataclasses.replace(loop, eval_stand="sit")


def test_load_policy_picks_the_trainers_actions(chain_run):
    run_dir, _ = chain_run
    policy = load_policy(run_dir)
    env = ChainEnv(CHAIN)
    learner = dqn.make_learner(policy.config.dqn, env.num_actions, 0)
    ckpt = checkpoint.StageCheckpoints(run_dir / "stage0-front")
    params, _ = ckpt.restore_best(policy.params)
    ckpt.close()
    obs = jnp.stack([env._obs(jnp.int32(p), jnp.int32(0)) for p in range(CHAIN)])
    np.testing.assert_array_equal(jax.jit(policy)(obs), learner.greedy(params, obs))
    assert int(policy(obs[0])) == 1, "the learned policy moves right"
    with pytest.raises(ValueError, match="stand='hold' needs a robot's flags"):
        dataclasses.replace(policy, stand="hold")


def test_export_policy_copies_what_loads_it_and_never_overwrites(chain_run, tmp_path):
    run_dir, _ = chain_run
    before = sorted(p.relative_to(run_dir) for p in run_dir.rglob("*"))
    dest = export_policy(run_dir, tmp_path / "shipped", figures={"success_rate": 1.0})
    assert sorted(p.name for p in dest.iterdir()) == [
        "config.json",
        "env.json",
        "eval.json",
        "stage0-front",
    ]
    assert [p.name for p in (dest / "stage0-front").iterdir()] == ["best"]
    shipped = sorted(p.relative_to(dest) for p in dest.rglob("*"))
    original, copy = load_policy(run_dir), load_policy(dest)
    assert sorted(p.relative_to(dest) for p in dest.rglob("*")) == shipped, "loading wrote nothing"
    for a, b in zip(jax.tree.leaves(original.params), jax.tree.leaves(copy.params), strict=True):
        np.testing.assert_array_equal(a, b)
    assert json.loads((dest / "eval.json").read_text()) == {"success_rate": 1.0}
    assert not (dest / "stage0-front" / "latest").exists(), "loading opened best read-only"
    with pytest.raises(FileExistsError, match="shipped: exists"):
        export_policy(run_dir, dest)
    assert sorted(p.relative_to(run_dir) for p in run_dir.rglob("*")) == before


def test_same_seed_same_metrics_other_seed_differs(chain_run, tmp_path):
    run_dir, _ = chain_run
    again = training.train(_cfg(), tmp_path / "again", env=ChainEnv(CHAIN), progress=False)
    assert _evals(tmp_path / "again") == _evals(run_dir)
    other = training.train(_cfg(seed=1), tmp_path / "other", env=ChainEnv(CHAIN), progress=False)
    a = [r["train/loss"] for r in _rows(run_dir)]
    b = [r["train/loss"] for r in _rows(tmp_path / "other")]
    assert a != b
    assert again[0].best == chain_run[1][0].best
    assert other[0].best is not None


@pytest.mark.parametrize("absorbing", [False, True])
def test_absorbing_terminal_stops_a_paying_step_reward_from_beating_the_goal(tmp_path, absorbing):
    """The paper's trap in miniature: every step pays +0.5, the goal +1 once. Paid once, the
    goal is worth less than loitering until the timeout, so the learner avoids it; repeated
    forever (absorbing), reaching it is the best there is."""
    cfg = _cfg(total=6000)
    cfg = dataclasses.replace(
        cfg, dqn=dataclasses.replace(cfg.dqn, gamma=0.95, absorbing_terminal=absorbing)
    )
    env = ChainEnv(CHAIN, step_reward=0.5)
    results = training.train(cfg, tmp_path / "run", env=env, progress=False)
    last = _evals(tmp_path / "run")[-1]
    if absorbing:
        assert last["eval/success_rate"] == 1.0
        assert last["eval/mean_steps_to_goal"] == CHAIN - 1
    else:
        assert results[0].best["eval/success_rate"] < 1.0
        assert last["eval/success_rate"] == 0.0


def test_the_chunk_refuses_a_learner_that_would_not_average_gradients():
    cfg = _cfg()
    env = ChainEnv(CHAIN)
    plain = dqn.make_learner(cfg.dqn, env.num_actions, 0)
    with pytest.raises(ValueError, match="axis_name='data'.*not averaged"):
        training.make_chunk(env, plain, cfg, cfg.stage_plan()[0], teacher=False)


def test_the_chunk_is_traced_once():
    cfg = _cfg()
    env = ChainEnv(CHAIN)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    stage = cfg.stage_plan()[0]
    chunk = training.make_chunk(env, learner, cfg, stage, teacher=False)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(0))
    for _ in range(6):
        state, m = chunk.run(state, jnp.zeros(()))
    assert chunk.traces() == 1
    assert int(state.transitions) == 6 * cfg.loop.chunk_transitions()
    assert float(m["updated"]) > 0


def test_generation_learns_from_its_teacher(chain_run, tmp_path):
    """Stage 1 acts with stage 0's greedy policy (+10 % noise) and learns a new network."""
    cfg = _cfg()
    cfg = config.TrainConfig(
        dqn=cfg.dqn,
        replay=cfg.replay,
        loop=cfg.loop,
        # 10 % teacher noise: learning off-policy from a near-deterministic teacher alone
        # leaves the values of the actions it never takes unlearned.
        stages=(
            config.StageConfig("front", 8000),
            config.StageConfig("three", 4000, teacher_epsilon=0.1),
        ),
    )
    results = training.train(cfg, tmp_path / "gen", env=ChainEnv(CHAIN), progress=False)
    assert [r.stage for r in results] == [0, 1]
    assert results[1].best["eval/success_rate"] == 1.0
    rows = [r for r in _rows(tmp_path / "gen") if r["stage"] == 1]
    # The teacher is near-greedy, so episodes end quickly from the first chunk on.
    assert rows[0]["train/ended_success"] > 0
    assert (tmp_path / "gen" / "stage1-three" / "best").is_dir()


@pytest.fixture(scope="module")
def ensemble_dir(chain_run, tmp_path_factory):
    """The chain run's policy with a second network: its own parameters halved."""
    run_dir, _ = chain_run
    root = tmp_path_factory.mktemp("ensemble")
    other = export_policy(run_dir, root / "other")
    ckpt = checkpoint.StageCheckpoints(other / "stage0-front")
    params, meta = ckpt.restore_best(load_policy(run_dir).params)
    ckpt.save_best(10**9, jax.tree.map(lambda x: 0.5 * x, params), meta)
    ckpt.close()
    return export_policy(run_dir, root / "ens", members=[other])


def test_an_ensemble_acts_by_its_networks_mean_action_values(chain_run, ensemble_dir):
    run_dir, _ = chain_run
    assert json.loads((ensemble_dir / POLICY_FILE).read_text()) == {
        "mirror": "off",
        "ensemble": ["members/1"],
    }
    policy, alone = load_policy(ensemble_dir), load_policy(run_dir)
    assert policy.networks == 2 and alone.networks == 1
    env = ChainEnv(CHAIN)
    learner = dqn.make_learner(policy.config.dqn, env.num_actions, 0)
    obs = jnp.stack([env._obs(jnp.int32(p), jnp.int32(0)) for p in range(CHAIN)])
    halved = jax.tree.map(lambda x: 0.5 * x, alone.params)
    mean = (learner.q_values(alone.params, obs) + learner.q_values(halved, obs)) / 2
    np.testing.assert_allclose(policy.q_function()(policy.params, obs), mean, rtol=1e-6)
    np.testing.assert_array_equal(jax.jit(policy)(obs), jnp.argmax(mean, axis=-1))
    assert int(policy(obs[0])) == int(jnp.argmax(mean[0]))
    # Without its members, the folder is the run's own network.
    own = load_policy(ensemble_dir, ensemble=False)
    assert own.networks == 1
    for a, b in zip(jax.tree.leaves(own.params), jax.tree.leaves(alone.params), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="an ensemble of 2 networks; export its members"):
        export_policy(ensemble_dir, ensemble_dir.parent / "again")
    assert not (ensemble_dir.parent / "again").exists()


@pytest.mark.parametrize(
    "ensemble, message",
    [
        ([], "non-empty list of folders"),
        (["/abs/member"], "non-empty list of folders"),
        (["members/9"], "member .*members/9: .*neither a run directory"),
    ],
)
def test_a_bad_ensemble_is_refused_naming_the_file(ensemble_dir, tmp_path, ensemble, message):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(ensemble_dir, bad)
    (bad / POLICY_FILE).write_text(json.dumps({"mirror": "off", "ensemble": ensemble}))
    with pytest.raises(checkpoint.CheckpointError, match=f"policy.json.*{message}"):
        load_policy(bad)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("observation", "rich", r"env.observation 'rich' \(this policy"),
        ("task", "far", r"task 'far' \(this policy: 'front'\)"),
    ],
)
def test_an_ensemble_member_of_another_network_is_refused_and_nothing_exported(
    chain_run, ensemble_dir, tmp_path, field, value, message
):
    import shutil

    run_dir, _ = chain_run
    foreign = tmp_path / "foreign"
    shutil.copytree(ensemble_dir / "members" / "1", foreign)
    cfg = json.loads((foreign / "config.json").read_text())
    cfg["env"][field] = value
    (foreign / "config.json").write_text(json.dumps(cfg))
    if field == "task":  # the stage folder is named after its task
        (foreign / "stage0-front").rename(foreign / f"stage0-{value}")
    with pytest.raises(checkpoint.CheckpointError, match=message):
        export_policy(run_dir, tmp_path / "mixed", members=[foreign])
    assert not (tmp_path / "mixed").exists() and not (tmp_path / "mixed.tmp").exists()


def test_a_saved_policy_teaches_the_first_stage(chain_run, ensemble_dir, tmp_path):
    """``teacher`` makes a saved run act in the first stage and, with ``init_from_teacher``,
    start its network; with a vanishing learning rate the new best is the teacher itself (of
    an ensemble, its folder's own network)."""
    teacher_dir, _ = chain_run
    base = _cfg()
    cfg = config.TrainConfig(
        dqn=dataclasses.replace(base.dqn, learning_rate=1e-12),
        replay=base.replay,
        loop=dataclasses.replace(base.loop, eval_every=400),
        stages=(config.StageConfig("front", 400, teacher_epsilon=0.0, init_from_teacher=True),),
        teacher=str(ensemble_dir),  # of an ensemble, the folder's own network teaches
    )
    results = training.train(cfg, tmp_path / "taught", env=ChainEnv(CHAIN), progress=False)
    assert results[0].best["eval/success_rate"] == 1.0
    # The greedy teacher walks the chain from the first step: every episode ends at the goal.
    row = _rows(tmp_path / "taught")[0]
    assert row["train/ended"] > 0 and row["train/ended_success"] == row["train/ended"]
    learned = load_policy(tmp_path / "taught").params
    same = jax.tree.map(
        lambda a, b: np.allclose(a, b, rtol=0, atol=1e-9), learned, load_policy(teacher_dir).params
    )
    assert all(jax.tree.leaves(same))


def test_with_teacher_ensemble_every_network_of_the_teacher_acts_and_teaches(chain_run, tmp_path):
    """``teacher_ensemble``: an ensemble teacher acts, and gives the margin loss its actions,
    by the mean of its networks' values, while the learner starts from the folder's own
    network. Its second network here is the first with action 0 (left) raised by 100, so
    the ensemble walks left where the folder's own network alone walks the chain."""
    teacher_dir, _ = chain_run
    left = export_policy(teacher_dir, tmp_path / "left")
    ckpt = checkpoint.StageCheckpoints(left / "stage0-front")
    params, meta = ckpt.restore_best(load_policy(teacher_dir).params)
    raise_left = lambda x: x + 100.0 * (jnp.arange(3) == 0) if x.shape == (3,) else x  # noqa: E731
    ckpt.save_best(10**9, jax.tree.map(raise_left, params), meta)
    ckpt.close()
    ensemble = export_policy(teacher_dir, tmp_path / "ens", members=[left])
    base = _cfg()
    cfg = config.TrainConfig(
        dqn=dataclasses.replace(base.dqn, learning_rate=1e-12, teacher_margin=1.0),
        replay=base.replay,
        loop=dataclasses.replace(base.loop, eval_every=400),
        stages=(config.StageConfig("front", 1200, teacher_epsilon=0.0, init_from_teacher=True),),
        teacher=str(ensemble),
        teacher_ensemble=True,
    )
    training.train(cfg, tmp_path / "taught", env=ChainEnv(CHAIN), progress=False)
    rows = [r for r in _rows(tmp_path / "taught") if "train/ended" in r]
    assert sum(r["train/ended"] for r in rows) > 0
    assert all(r["train/ended_success"] == 0 for r in rows), "the ensemble walks left"
    # The learner (the folder's own network, unchanged) walks right where it is taught left.
    assert rows[-1]["train/updated"] > 0 and rows[-1]["train/teacher_agreement"] < 0.5
    same = jax.tree.map(
        lambda a, b: np.allclose(a, b, rtol=0, atol=1e-9),
        load_policy(tmp_path / "taught").params,
        load_policy(teacher_dir).params,
    )
    assert all(jax.tree.leaves(same))


def test_a_fresh_network_imitates_its_teacher_through_the_margin_loss(
    chain_run, tmp_path, monkeypatch
):
    """``dqn.teacher_margin``: a fresh network learning only from its teacher's own actions
    (no noise, the teacher acting throughout) is held to them by the margin loss, the
    teacher's actions coming from :func:`training.teacher_actions` (its judged rules), and
    the metrics report how often its greedy action is the teacher's."""
    teacher_dir, _ = chain_run
    built = []
    real = training.teacher_actions

    def spy(env, learner, loop, networks=1):
        built.append((loop, networks))
        return real(env, learner, loop, networks)

    monkeypatch.setattr(training, "teacher_actions", spy)
    base = _cfg()
    cfg = config.TrainConfig(
        dqn=dataclasses.replace(base.dqn, teacher_margin=1.0, teacher_gap=0.5),
        replay=base.replay,
        loop=dataclasses.replace(base.loop, eval_every=2000),
        stages=(config.StageConfig("front", 2000, teacher_epsilon=0.0),),
        teacher=str(teacher_dir),
    )
    results = training.train(cfg, tmp_path / "margin", env=ChainEnv(CHAIN), progress=False)
    assert results[0].best["eval/success_rate"] == 1.0
    assert built == [(cfg.loop, 1)], "the loop takes the teacher's actions by the run's rules"
    rows = [r for r in _rows(tmp_path / "margin") if r.get("train/updated", 0) > 0]
    assert rows and rows[-1]["train/teacher_agreement"] > 0.9
    assert rows[0]["train/teacher_agreement"] < rows[-1]["train/teacher_agreement"]
    assert rows[-1]["train/margin_loss"] < rows[0]["train/margin_loss"]
    with pytest.raises(ValueError, match="dqn.teacher_margin=1.0 needs a teacher"):
        config.TrainConfig(dqn=cfg.dqn)


def test_the_learner_takes_over_at_the_handover_at_epsilon_end(chain_run, tmp_path):
    """After ``handover_steps`` the learner acts at ``dqn.epsilon_end``, not on the schedule,
    and the metrics report the rate that acted: the teacher's before, the learner's after."""
    teacher_dir, _ = chain_run
    base = _cfg()
    cfg = config.TrainConfig(
        dqn=dataclasses.replace(base.dqn, learning_rate=1e-12, epsilon_end=0.3),
        replay=base.replay,
        loop=dataclasses.replace(base.loop, eval_every=1200),
        stages=(
            config.StageConfig(
                "front", 1200, teacher_epsilon=0.0, init_from_teacher=True, handover_steps=400
            ),
        ),
        teacher=str(teacher_dir),
    )
    training.train(cfg, tmp_path / "handed", env=ChainEnv(CHAIN), progress=False)
    rows = _rows(tmp_path / "handed")  # one row per chunk of 8 robots x 50 steps
    assert [r["train/epsilon"] for r in rows] == pytest.approx([0.0, 0.3, 0.3])
    assert rows[0]["train/ended_success"] == rows[0]["train/ended"], "the greedy teacher"


@pytest.mark.parametrize("teacher", ["other network", "missing"])
def test_a_bad_teacher_is_refused_before_the_run_directory_is_touched(chain_run, tmp_path, teacher):
    run_dir = tmp_path / "kept"
    run_dir.mkdir()
    (run_dir / "config.json").write_text("{}")  # stands for a run that --overwrite would replace
    name = str(chain_run[0]) if teacher == "other network" else str(tmp_path / "nowhere")
    cfg = dataclasses.replace(
        _cfg(), dqn=dataclasses.replace(_cfg().dqn, hidden=(16,)), teacher=name
    )
    message = {
        "other network": r"teacher=.*dqn.hidden \(32, 32\) \(this run: \(16,\)\)",
        "missing": r"teacher=.*nowhere.*neither a run directory",
    }[teacher]
    with pytest.raises(ValueError, match=message):
        training.train(cfg, run_dir, env=ChainEnv(CHAIN), overwrite=True, progress=False)
    assert (run_dir / "config.json").read_text() == "{}"


def test_resume_continues_after_an_interruption(tmp_path, monkeypatch):
    cfg = _cfg(total=6000)
    run_dir = tmp_path / "run"
    original = RunLogger.record

    def interrupt(self, **kw):
        original(self, **kw)
        if kw["transitions"] >= 4000:
            raise KeyboardInterrupt

    monkeypatch.setattr(RunLogger, "record", interrupt)
    with pytest.raises(KeyboardInterrupt):
        training.train(cfg, run_dir, env=ChainEnv(CHAIN), progress=False)
    monkeypatch.setattr(RunLogger, "record", original)
    with pytest.raises(training.RunError, match="already holds a run"):
        training.train(cfg, run_dir, env=ChainEnv(CHAIN), progress=False)
    results = training.train(None, run_dir, env=ChainEnv(CHAIN), resume=True, progress=False)
    rows = _rows(run_dir)
    steps = [r["transitions"] for r in rows]
    assert steps[-1] == 6000
    resumed_from = steps.index(4000) + 1
    assert steps[resumed_from] == 4400, "resumes from the checkpoint at 4000, not from 0"
    walls = [r["wall_s"] for r in rows]
    assert walls[resumed_from] > walls[resumed_from - 1], "wall_s goes on from the checkpoint's"
    assert results[0].best is not None


def test_checkpoint_round_trip_gives_identical_pytrees(tmp_path):
    cfg = _cfg()
    env = ChainEnv(CHAIN)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    state = training.init_state(env, learner, cfg, jax.random.PRNGKey(3))
    ckpt = checkpoint.StageCheckpoints(tmp_path / "s")
    saved = training._resumable(state)
    ckpt.save_latest(7, saved, {"evals": 1, "best_score": 0.5})
    restored, meta = ckpt.restore_latest(saved)
    ckpt.close()
    assert meta["best_score"] == 0.5
    assert jax.tree.structure(restored) == jax.tree.structure(saved)
    for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(saved), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_run_directories_are_refused_and_left_untouched(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(training.RunError, match="not a bipedrl run"):
        training.train(_cfg(), foreign, env=ChainEnv(CHAIN), progress=False)
    assert (foreign / "notes.txt").read_text() == "mine"
    with pytest.raises(training.RunError, match="nothing to resume"):
        training.train(None, tmp_path / "missing", resume=True, progress=False)
    with pytest.raises(checkpoint.CheckpointError, match="no config.json"):
        load_policy(foreign)


def test_evaluator_counts_every_goal():
    env = ChainEnv(CHAIN)
    cfg = _cfg()
    learner = dqn.make_learner(cfg.dqn, env.num_actions, 0, axis_name=distributed.AXIS)
    params = learner.init(jax.random.PRNGKey(0), jnp.zeros((1, env.observation_size))).params
    evaluator = jax.jit(evaluate.make_evaluator(env, learner.q_values, 3))
    out = evaluator(params.online, jax.random.PRNGKey(0))
    assert float(out["episodes"]) == 3
    total = float(out["success_rate"] + out["fall_rate"] + out["timeout_rate"])
    assert total == pytest.approx(1.0)


def test_evaluator_tells_falls_on_the_goal_from_falls_before_it():
    env = GoalOutcomeEnv()
    evaluator = jax.jit(evaluate.make_evaluator(env, lambda p, obs: obs @ p, 4))
    out = jax.device_get(evaluator(jnp.ones((1, env.num_actions)), jax.random.PRNGKey(0)))
    assert float(out["episodes"]) == 12
    assert float(out["fall_rate"]) == pytest.approx(2 / 3)
    assert float(out["fall_after_goal_rate"]) == pytest.approx(1 / 3), "goal 0's falls alone"
    assert float(out["success_rate"]) == pytest.approx(1 / 3)
    np.testing.assert_allclose(out["success_by_goal"], [0.0, 0.0, 1.0])


@pytest.mark.parametrize(
    ("rate", "n", "low", "high"),
    [(0.5, 100, 0.4038, 0.5962), (0.0, 100, 0.0, 0.0370), (1.0, 10, 0.7225, 1.0)],
)
def test_wilson_interval_matches_the_textbook_values(rate, n, low, high):
    assert evaluate.wilson_interval(rate, n) == pytest.approx((low, high), abs=1e-4)


def test_wilson_interval_refuses_what_is_not_a_proportion():
    with pytest.raises(ValueError, match="n=0"):
        evaluate.wilson_interval(0.5, 0)
    with pytest.raises(ValueError, match=r"rate=1.2: a proportion lies in \[0, 1\]"):
        evaluate.wilson_interval(1.2, 10)


@pytest.mark.parametrize(
    ("observation", "compact", "stored"),
    [("rich", True, 154), ("rich", False, 486), ("binary", True, 110)],
)
def test_compact_obs_shrinks_the_buffer_and_the_learner_still_sees_float32(
    observation, compact, stored
):
    base = config.TrainConfig()
    cfg = dataclasses.replace(
        base,
        dqn=dataclasses.replace(base.dqn, hidden=(16,), batch_size=8, random_steps=0, mirror=True),
        replay=config.ReplayConfig(capacity=64, compact_obs=compact),
        loop=dataclasses.replace(base.loop, num_envs=8, chunk_steps=2),
    )
    env = make_env("biped4", "front", observation=observation)
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors, axis_name=distributed.AXIS)
    seen = []

    def update(state, batch, taught=None):
        seen.append((batch.obs.shape, batch.obs.dtype, batch.next_obs.shape))
        return learner.update(state, batch, taught)

    watched = learner._replace(update=update)
    chunk = training.make_chunk(env, watched, cfg, cfg.stage_plan()[0], teacher=False)
    key = jax.random.PRNGKey(0)
    state = jax.eval_shape(lambda: training.init_state(env, watched, cfg, key))
    # Each row: the observation once, int32 action and slot, float32 reward, two bools.
    assert replay.nbytes(state.buffer.data) == stored * 64
    jax.eval_shape(chunk.run, state, jnp.zeros(()))
    size = env.observation_size
    obs_dtype = jnp.int8 if observation == "binary" else jnp.float32
    assert seen and all(s == ((8, size), obs_dtype, (8, size)) for s in seen)


def test_compact_obs_needs_a_biped():
    with pytest.raises(ValueError, match="replay.compact_obs=true needs a biped environment"):
        training.obs_storage(ChainEnv(4), compact=True)
    pack, unpack = training.obs_storage(ChainEnv(4), compact=False)
    assert pack(3) == unpack(3) == 3


def test_truncation_gap_sizes_the_ring_from_the_episode_length():
    base = config.TrainConfig()
    boot = dataclasses.replace(
        base,
        replay=config.ReplayConfig(capacity=6400),
        loop=dataclasses.replace(base.loop, num_envs=64, chunk_steps=10, bootstrap_on_timeout=True),
    )
    # A truncation ends an episode, so two in one robot lie an episode length apart.
    assert training.truncation_gap(make_env("biped4", "front"), boot) == 500
    assert training.truncation_gap(ChainEnv(episode_length=20), boot) == 20
    # An environment that does not say may truncate at any step: a ring entry per row.
    assert training.truncation_gap(object(), boot) == 1
    # Without bootstrapping on timeouts every episode end is terminal and nothing is kept:
    # a gap of the buffer's rows leaves one entry per robot.
    off = dataclasses.replace(boot, loop=dataclasses.replace(boot.loop, bootstrap_on_timeout=False))
    assert training.truncation_gap(make_env("biped4", "front"), off) == 100
