"""Tests of the run configuration: validation, JSON round trips, overrides and presets."""

from __future__ import annotations

import dataclasses
import re

import pytest

from bipedrl import config
from bipedrl.config import DQNConfig, LoopConfig, ReplayConfig, StageConfig, TrainConfig
from bipedrl.env_config import EnvConfig


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: DQNConfig(hidden=(250, 0)), "dqn.hidden[1]"),
        (lambda: DQNConfig(hidden=[250]), "dqn.hidden"),
        (lambda: DQNConfig(head="tree"), "dqn.head"),
        (lambda: DQNConfig(layer_norm=1), "dqn.layer_norm"),
        (lambda: DQNConfig(learning_rate=0.0), "dqn.learning_rate"),
        (lambda: DQNConfig(adam_eps=-1.0), "dqn.adam_eps"),
        (lambda: DQNConfig(gamma=1.0), "dqn.gamma"),
        (lambda: DQNConfig(batch_size=0), "dqn.batch_size"),
        (lambda: DQNConfig(batch_size=32.0), "dqn.batch_size"),
        (lambda: DQNConfig(double_q="yes"), "dqn.double_q"),
        (lambda: DQNConfig(loss="l1"), "dqn.loss"),
        (lambda: DQNConfig(huber_delta=0.0), "dqn.huber_delta"),
        (lambda: DQNConfig(max_grad_norm=-1.0), "dqn.max_grad_norm"),
        (lambda: DQNConfig(n_step=0), "dqn.n_step"),
        (lambda: DQNConfig(target_update="soft"), "dqn.target_update"),
        (lambda: DQNConfig(target_period=0), "dqn.target_period"),
        (lambda: DQNConfig(tau=0.0), "dqn.tau"),
        (lambda: DQNConfig(updates_per_step=0), "dqn.updates_per_step"),
        (lambda: DQNConfig(epsilon_start=1.5), "dqn.epsilon_start"),
        (lambda: DQNConfig(epsilon_end=-0.1), "dqn.epsilon_end"),
        (lambda: DQNConfig(epsilon_decay_steps=-1), "dqn.epsilon_decay_steps"),
        (lambda: DQNConfig(random_steps=-1), "dqn.random_steps"),
        (lambda: ReplayConfig(capacity=0), "replay.capacity"),
        (lambda: ReplayConfig(compact_obs="yes"), "replay.compact_obs"),
        (lambda: LoopConfig(num_envs=0), "loop.num_envs"),
        (lambda: LoopConfig(total_steps=0), "loop.total_steps"),
        (lambda: LoopConfig(chunk_steps=0), "loop.chunk_steps"),
        (lambda: LoopConfig(eval_every=0), "loop.eval_every"),
        (lambda: LoopConfig(eval_episodes=0), "loop.eval_episodes"),
        (lambda: LoopConfig(seed=-1), "loop.seed"),
        (lambda: LoopConfig(bootstrap_on_timeout="no"), "loop.bootstrap_on_timeout"),
        (lambda: LoopConfig(eval_mirror="both"), "loop.eval_mirror"),
        (lambda: LoopConfig(act_mirror="yes", eval_mirror="mean"), "loop.act_mirror"),
        (lambda: LoopConfig(act_mirror=True), "loop.act_mirror"),
        (lambda: StageConfig(task="moon", total_steps=10), "stage.task"),
        (lambda: StageConfig(task="front", total_steps=0), "stage.total_steps"),
        (lambda: StageConfig("front", 10, teacher_epsilon=2.0), "stage.teacher_epsilon"),
        (lambda: StageConfig("front", 10, init_from_teacher=0), "stage.init_from_teacher"),
        (lambda: StageConfig("front", 10, handover_steps=11), "stage.handover_steps"),
        (lambda: TrainConfig(dqn=ReplayConfig()), "dqn"),
        (lambda: TrainConfig(stages=[StageConfig("front", 10)]), "stages"),
        (
            lambda: TrainConfig(replay=ReplayConfig(capacity=10), loop=LoopConfig(num_envs=16)),
            "replay.capacity",
        ),
        (
            lambda: TrainConfig(replay=ReplayConfig(capacity=31), loop=LoopConfig(chunk_steps=1)),
            "dqn.batch_size",
        ),
        (lambda: TrainConfig(loop=LoopConfig(chunk_steps=30_000)), "loop.eval_every"),
        (
            lambda: TrainConfig(loop=LoopConfig(total_steps=10, chunk_steps=100)),
            "loop.total_steps",
        ),
        (lambda: TrainConfig(stages=(StageConfig("front", 10),)), "stages[0].total_steps"),
        (
            lambda: TrainConfig(stages=(StageConfig("front", 10**6, init_from_teacher=True),)),
            "stages[0].init_from_teacher",
        ),
        (lambda: TrainConfig(teacher=3), "teacher"),
        (lambda: TrainConfig(teacher="biped4/front", teacher_ensemble=1), "teacher_ensemble"),
        (lambda: TrainConfig(teacher_ensemble=True), "teacher_ensemble"),
    ],
)
def test_every_validation_names_its_field(build, field):
    # The field's full dotted name, not a longer one ending in it (dqn vs replay.dqn).
    with pytest.raises(ValueError, match=r"(^|[\s:])" + re.escape(field) + r"(?![\w.\[])"):
        build()


def test_defaults_are_the_papers():
    cfg = config.preset("paper")
    assert cfg.dqn.hidden == (250, 250) and cfg.dqn.head == "flat"
    assert cfg.dqn.batch_size == 32 and cfg.dqn.random_steps == 50_000
    assert cfg.dqn.target_update == "hard"
    assert cfg.replay.capacity == 1_000_000
    assert cfg.loop.num_envs == 1 and cfg.loop.eval_every == 20_000
    assert cfg.loop.eval_episodes == 10 and not cfg.loop.bootstrap_on_timeout
    assert [s.task for s in cfg.stages] == ["front", "three"]
    assert cfg.stages[1].teacher_epsilon == 0.01


@pytest.mark.parametrize("name", sorted(config.PRESETS))
def test_json_round_trip_of_every_preset(name):
    cfg = config.preset(name)
    again = config.from_json(config.to_json(cfg))
    assert again == cfg
    assert isinstance(again.dqn.hidden, tuple) and isinstance(again.stages, tuple)


def test_round_trip_restores_nested_tuples():
    cfg = TrainConfig(env=EnvConfig(task="custom", goals=((1.0, 0.0, 0.0), (0.5, 0.5, 45.0))))
    again = config.from_json(config.to_json(cfg))
    assert again == cfg and isinstance(again.env.goals[0], tuple)


def test_preset_is_built_fresh_and_unknown_named():
    assert config.preset("quick") == config.preset("quick")
    assert config.preset("quick") is not config.preset("quick")
    with pytest.raises(ValueError, match=r"'gpu'.*'quick'"):
        config.preset("tpu")


def test_presets_fit_their_buffers_and_chunks():
    quick = config.preset("quick")
    assert quick.loop.num_envs == 16 and quick.loop.eval_episodes == 2
    assert quick.replay.rows(quick.loop.num_envs) == 2000
    gpu = config.preset("gpu")
    assert gpu.loop.num_envs == 16_384 and gpu.loop.eval_episodes == 100
    assert gpu.replay.rows(gpu.loop.num_envs) == 1024
    assert gpu.loop.eval_every % gpu.loop.chunk_transitions() == 0


def test_from_dict_refuses_unknown_keys_and_names_allowed():
    data = config.to_dict(TrainConfig())
    data["dqn"]["lr"] = 1e-3
    with pytest.raises(ValueError, match=r"'dqn\.lr'.*dqn\.learning_rate"):
        config.from_dict(data)
    with pytest.raises(ValueError, match=r"'optimiser'.*env, dqn, replay, loop, stages"):
        config.from_dict({"optimiser": {}})


def test_from_dict_refuses_wrong_types_and_names_stage():
    with pytest.raises(ValueError, match=r"dqn\.batch_size"):
        config.from_dict({"dqn": {"batch_size": "32"}})
    with pytest.raises(ValueError, match=r"dqn\.double_q"):
        config.from_dict({"dqn": {"double_q": 1}})
    with pytest.raises(ValueError, match=r"stages\[1\]: stage\.task"):
        config.from_dict(
            {
                "stages": [
                    {"task": "front", "total_steps": 10**6},
                    {"task": "moon", "total_steps": 10**6},
                ]
            }
        )
    with pytest.raises(ValueError, match=r"stages\[0\].*task"):
        config.from_dict({"stages": [{"total_steps": 10**6}]})


def test_from_dict_fills_missing_keys_with_defaults():
    assert config.from_dict({"dqn": {"gamma": 0.9}}) == TrainConfig(dqn=DQNConfig(gamma=0.9))


def test_overrides_parse_each_type():
    cfg = config.with_overrides(
        TrainConfig(),
        [
            "dqn.learning_rate=3e-4",
            "env.task=three",
            "dqn.hidden=256, 256",
            "loop.bootstrap_on_timeout=true",
            "dqn.double_q=0",
            "replay.capacity=2e6",
            "loop.num_envs=1_000",
            "loop.chunk_steps=20",
            "env.weights.feet=-5",
            "env.goals=1,0,0;0.5,-0.5,45",
            'stages=[{"task": "front", "total_steps": 100000}]',
        ],
    )
    assert cfg.dqn.learning_rate == 3e-4 and isinstance(cfg.dqn.learning_rate, float)
    assert cfg.env.task == "three"
    assert cfg.dqn.hidden == (256, 256)
    assert cfg.loop.bootstrap_on_timeout is True and cfg.dqn.double_q is False
    assert cfg.replay.capacity == 2_000_000 and cfg.loop.num_envs == 1000
    assert cfg.env.weights.feet == -5.0
    assert cfg.env.goals == ((1.0, 0.0, 0.0), (0.5, -0.5, 45.0))
    assert cfg.stages == (StageConfig(task="front", total_steps=100_000),)
    assert config.with_overrides(cfg, ["dqn.hidden=", "stages="]).dqn.hidden == ()


def test_overrides_validate_once_at_the_end():
    # Raising num_envs alone would break eval_every; together with it, it is fine.
    cfg = config.with_overrides(TrainConfig(), ["loop.num_envs=64", "loop.eval_every=64000"])
    assert cfg.loop.num_envs == 64


def test_overrides_leave_the_original_alone():
    cfg = TrainConfig()
    config.with_overrides(cfg, ["dqn.gamma=0.5"])
    assert cfg.dqn.gamma == 0.99


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("dqn.lr=1", r"'dqn\.lr'.*dqn\.learning_rate"),
        ("model.lr=1", r"'model\.lr'.*env, dqn"),
        ("dqn.gamma.x=1", r"dqn\.gamma is a float with no fields"),
        ("stages.0.task=front", r"stages is a tuple.* with no fields"),
        ("env.weights=1", r"env\.weights is a group.*env\.weights\.time"),
        ("dqn.batch_size=many", r"dqn\.batch_size='many' cannot be read as int"),
        ("dqn.batch_size=2.5", r"dqn\.batch_size='2\.5' cannot be read as int"),
        ("dqn.gamma=high", r"dqn\.gamma='high' cannot be read as float"),
        ("dqn.gamma=nan", r"dqn\.gamma='nan' cannot be read as float"),
        ("dqn.double_q=maybe", r"dqn\.double_q='maybe' cannot be read as bool"),
        ("dqn.hidden=256,x", r"dqn\.hidden='256,x' cannot be read as tuple\[int, \.\.\.\]"),
        ("env.goals=1,2", r"env\.goals='1,2' cannot be read as tuple\[tuple\[float"),
        ("env.goals=1,2,3,4", r"env\.goals='1,2,3,4' cannot be read"),
        ("dqn.gamma", r"key=value"),
        ("dqn.gamma=2.0", r"dqn\.gamma=2\.0 is out of range"),
        ("dqn.teacher_margin=-1", r"dqn\.teacher_margin=-1\.0 is out of range"),
        ("dqn.teacher_gap=0", r"dqn\.teacher_gap=0\.0 is out of range"),
    ],
)
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        config.with_overrides(TrainConfig(), [override])


def test_frozen():
    cfg = TrainConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.dqn.gamma = 0.5  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.loop = LoopConfig()  # type: ignore[misc]


def test_stage_plan_defaults_to_one_stage():
    cfg = TrainConfig(env=EnvConfig(task="side"), loop=LoopConfig(total_steps=40_000))
    assert cfg.stage_plan() == (StageConfig(task="side", total_steps=40_000),)
    curriculum = config.paper_curriculum(front_steps=10**6, three_steps=2 * 10**6)
    assert TrainConfig(stages=curriculum).stage_plan() == curriculum
    assert ReplayConfig(capacity=1000).rows(16) == 62


@pytest.mark.parametrize("name", sorted(config.PRESETS))
@pytest.mark.parametrize("task", ["front", "turn"])
def test_single_task_keeps_every_preset_valid_with_its_first_stage_budget(name, task):
    cfg = config.preset(name)
    one = config.single_task(cfg, task)
    assert one.stages == () and one.env.task == task
    budget = cfg.stages[0].total_steps if cfg.stages else cfg.loop.total_steps
    assert one.loop.total_steps == budget
    assert one.stage_plan()[0].total_steps == budget
    with pytest.raises(ValueError, match=r"task='walk'.*front"):
        config.single_task(cfg, "walk")
