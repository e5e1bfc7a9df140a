"""``bipedrl`` command line: thin wrappers that parse, build a config and call the library.

Exit codes: 0 success, 2 bad input (config, run directory, checkpoint), 3 training stopped on
non-finite numbers, 130 interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import re
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from bipedrl import config as config_lib

if TYPE_CHECKING:
    from bipedrl.env import BipedEnv
    from bipedrl.policy import Policy

EPILOG = "Exit codes: 0 ok, 2 bad input, 3 non-finite training, 130 interrupted (Ctrl-C, SIGTERM)."


def _policy_arguments(
    p: argparse.ArgumentParser, tasks: Sequence[str], episodes: int, seed_help: str
) -> None:
    """The options of the commands that run a policy (``eval``, ``render``)."""
    from bipedrl.config import Q_RULES, STAND_RULES

    p.add_argument("policy", help="run directory, or a shipped policy such as biped4/front")
    p.add_argument("--task", choices=tasks, help="task (default: the policy's own)")
    p.add_argument(
        "--goals",
        help="goals \"x,y,heading_deg;...\" (metres, degrees) replacing the task's; the task's "
        "success rule stays (front, far, side, three: heading not checked; --task custom: checked)"
        "; default: the goals the policy trained on (its env.goals, else its task's)",
    )
    p.add_argument(
        "--episodes", type=int, default=episodes, help="episodes per goal (default: %(default)s)"
    )
    p.add_argument("--stage", type=int, help="which stage's best (default: the last)")
    p.add_argument(
        "--mirror",
        choices=Q_RULES,
        help="also consult each state's left-right mirror image: the mean or the max of the "
        "two views' action values, or right / left: act as the mirror image whenever the goal "
        "is on the other side; off: the network alone (default: the policy's own: its "
        "policy.json, else its run's loop.eval_mirror)",
    )
    p.add_argument(
        "--stand",
        choices=STAND_RULES,
        help="what it does once it stands on its goal: hold, every motor's target held while "
        "both soles are down; still, held from the first stable action there, a sole in the "
        "air or not; off: the network's actions (default: the policy's own, from its "
        "policy.json, else off)",
    )
    p.add_argument(
        "--physics",
        help="physics to run on instead of the policy's own, as FIELD=VALUE[,...] of "
        "env.physics (e.g. substeps=10 or torso_contacts=1); unnamed fields take their "
        "defaults, and mjcf is the MJCF's (default: the physics it was trained on)",
    )
    p.add_argument(
        "--push-speed",
        type=float,
        help="m/s of torso velocity each push adds, in a random horizontal direction, every "
        "env.push_interval actions (0: no pushes; default: the policy's env.push_speed)",
    )
    p.add_argument(
        "--reset-noise",
        type=float,
        help="uniform noise on the standing joint angles at reset, radians (default: the "
        "policy's env.reset_noise)",
    )
    p.add_argument(
        "--hold-steps",
        type=int,
        help="consecutive stable actions on the goal that make a success, 1 to 31 (default: "
        "the policy's env.goal_hold_steps; the paper's 20)",
    )
    p.add_argument("--seed", type=int, default=0, help=f"{seed_help} (default: %(default)s)")


def _parser() -> argparse.ArgumentParser:
    from bipedrl.env_config import TASK_NAMES
    from bipedrl.robots import ROBOTS

    p = argparse.ArgumentParser(prog="bipedrl", description=__doc__.splitlines()[0], epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser(
        "train",
        help="train a policy (a preset, optionally changed by --set)",
        description="Train with DQN and write a run directory: config.json, metrics.jsonl, "
        "tb/ (TensorBoard), per-stage best/ and latest/ Orbax checkpoints, curves.png.",
        epilog=EPILOG,
    )
    t.add_argument(
        "--preset",
        default="quick",
        choices=sorted(config_lib.PRESETS),
        help="starting configuration (default: %(default)s)",
    )
    t.add_argument("--robot", choices=ROBOTS, help="robot (default: the preset's, biped4)")
    t.add_argument(
        "--task",
        choices=TASK_NAMES,
        help="train this one task from scratch instead of the preset's curriculum",
    )
    t.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field by its dotted name, e.g. dqn.learning_rate=3e-4 "
        "(repeatable; see docs/config.md)",
    )
    t.add_argument(
        "-o",
        "--run-dir",
        type=pathlib.Path,
        help="run directory (default: runs/<preset>-<robot>-<task or curriculum>)",
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run-dir from its latest checkpoint",
    )
    t.add_argument("--overwrite", action="store_true", help="replace a run already in --run-dir")
    t.add_argument("--quiet", action="store_true", help="no progress line")
    t.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    multi = t.add_argument_group(
        "several processes (jax.distributed; see docs/scaling.md)",
        "Start one process per host with the same arguments and its own --process-id; "
        "--run-dir must be on a file system all hosts share. Each defaults to the environment "
        "variable in brackets.",
    )
    multi.add_argument(
        "--coordinator", metavar="HOST:PORT", help="process 0's address [JAX_COORDINATOR_ADDRESS]"
    )
    multi.add_argument(
        "--num-processes", type=int, metavar="N", help="processes in the run [JAX_NUM_PROCESSES]"
    )
    multi.add_argument(
        "--process-id", type=int, metavar="I", help="this process, 0..N-1 [JAX_PROCESS_ID]"
    )

    e = sub.add_parser(
        "eval",
        help="evaluate the best checkpoint of a run or a shipped policy",
        description="Run greedy episodes of a policy and print the paper's evaluation figures.",
        epilog=EPILOG,
    )
    _policy_arguments(e, TASK_NAMES, episodes=10, seed_help="evaluation seed")
    e.add_argument("--json", action="store_true", help="print the figures as JSON on stdout")

    r = sub.add_parser(
        "render",
        help="record a video of a policy's greedy episodes",
        description="Roll out greedy episodes of a policy and draw them off-screen (a camera "
        "following the torso, the goal as a green disc, the path walked as a trail) into an "
        "MP4 or GIF. OpenGL: MUJOCO_GL if set, else EGL, else OSMesa.",
        epilog=EPILOG,
    )
    _policy_arguments(r, TASK_NAMES, episodes=1, seed_help="reset-noise seed")
    r.add_argument(
        "--max-steps", type=int, help="cut each episode after this many actions (default: none)"
    )
    r.add_argument(
        "--size", default="640x480", help="frame size WIDTHxHEIGHT, pixels (default: %(default)s)"
    )
    r.add_argument(
        "-o",
        "--out",
        type=pathlib.Path,
        required=True,
        help="video to write: .mp4 (needs imageio-ffmpeg) or .gif",
    )
    r.add_argument("--quiet", action="store_true", help="no progress on stderr")

    x = sub.add_parser(
        "export",
        help="copy a run's best parameters into a small policy folder (or an ensemble)",
        description="Write a policy folder that bipedrl eval/render and load_policy take: the "
        "run's config.json, env.json and best checkpoint, with --member runs an ensemble "
        "acting on the mean of every network's action values. Nothing is overwritten.",
        epilog=EPILOG,
    )
    x.add_argument("run", type=pathlib.Path, help="run directory (or policy folder)")
    x.add_argument("dest", type=pathlib.Path, help="the new policy folder (must not exist)")
    x.add_argument(
        "--member",
        action="append",
        default=[],
        type=pathlib.Path,
        metavar="RUN",
        help="a further run whose best network joins the ensemble (repeat for more)",
    )
    x.add_argument(
        "--mirror",
        choices=config_lib.Q_RULES,
        help="the rule the policy acts by (default: the run's own)",
    )
    x.add_argument(
        "--stand",
        choices=config_lib.STAND_RULES,
        help="what the policy does once it stands on its goal (default: the run's own)",
    )
    x.add_argument("--stage", type=int, help="which stage's best (default: the last with one)")
    x.add_argument(
        "--figures",
        type=pathlib.Path,
        metavar="JSON",
        help="evaluation figures to keep beside it as eval.json (a JSON object)",
    )

    pl = sub.add_parser(
        "plot",
        help="draw learning curves of one or more runs",
        description="Score, mean Q, success, falls, TD loss and steps/s.",
    )
    pl.add_argument("runs", nargs="+", type=pathlib.Path, help="run directories")
    pl.add_argument(
        "-o", "--out", type=pathlib.Path, help="PNG to write (default: <first run>/curves.png)"
    )
    b = sub.add_parser(
        "bench",
        help="measure environment throughput: MJX against MuJoCo's C engine",
        description="Control steps per second of MJX (physics alone, and the full environment "
        "step) at several batch sizes, beside MuJoCo's C engine on one thread and "
        "mujoco.rollout over every core, measured in one run on this machine.",
    )
    from bipedrl import bench

    bench.add_arguments(b)
    return p


def parse_goals(text: str) -> tuple[tuple[float, float, float], ...]:
    """``"x,y,h;x,y,h"`` -> goals; a malformed entry raises ``ValueError`` naming it."""
    goals = []
    for i, part in enumerate(p for p in text.split(";") if p.strip()):
        fields = part.split(",")
        try:
            if len(fields) != 3:
                raise ValueError
            goals.append(tuple(float(f) for f in fields))
        except ValueError:
            raise ValueError(
                f"--goals entry {i} {part.strip()!r} must be x,y,heading_deg (three numbers)"
            ) from None
    if not goals:
        raise ValueError(f'--goals {text!r} holds no goal; expected "x,y,heading_deg;..."')
    return tuple(goals)


def _train(args: argparse.Namespace) -> int:
    from bipedrl import distributed, training

    distributed.initialize(args.coordinator, args.num_processes, args.process_id)

    cfg = None
    if not args.resume:
        cfg = config_lib.preset(args.preset)
        if args.robot:
            cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, robot=args.robot))
        if args.task:
            cfg = config_lib.single_task(cfg, args.task)
        cfg = config_lib.with_overrides(cfg, args.overrides)
    elif args.overrides or args.task or args.robot:
        raise ValueError("--resume continues the saved config; drop --set, --task and --robot")
    run_dir = args.run_dir
    if run_dir is None:
        if cfg is None:
            raise ValueError("--resume needs --run-dir")
        what = cfg.env.task if not cfg.stages else "-".join(s.task for s in cfg.stages)
        run_dir = pathlib.Path("runs") / f"{args.preset}-{cfg.env.robot}-{what}"
    results = training.train(
        cfg, run_dir, resume=args.resume, overwrite=args.overwrite, progress=not args.quiet
    )
    if not distributed.is_primary():
        return 0
    summary = {
        "run_dir": str(run_dir),
        "stages": [{"stage": r.stage, "task": r.task, "best": r.best} for r in results],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for r in results:
            best = r.best or {}
            print(
                f"stage {r.stage} {r.task}: best score {best.get('eval/score', float('nan')):+.3f}"
                f", success {best.get('eval/success_rate', 0):.0%} at "
                f"{best.get('transitions', 0):,} transitions"
            )
        print(f"run directory: {run_dir}")
    return 0


def _policy_and_env(args: argparse.Namespace) -> tuple[Policy, BipedEnv]:
    """The policy named on the command line and its environment (``--task``, ``--goals``,
    ``--physics``, ``--push-speed``, ``--reset-noise``, ``--hold-steps``)."""
    from bipedrl import policy, training
    from bipedrl.env_config import parse_physics

    try:
        physics = parse_physics(args.physics) if args.physics else None
    except ValueError as e:
        raise ValueError(f"--physics: {e}") from None
    pol = policy.load_policy(args.policy, stage=args.stage)
    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} must be >= 1")
    cfg = pol.config
    task = args.task or pol.task
    if args.goals:
        env_cfg = dataclasses.replace(cfg.env, task=task, goals=parse_goals(args.goals))
    elif task != pol.task:
        env_cfg = dataclasses.replace(cfg.env, task=task, goals=())
    else:  # the policy's own stage: training.stage_env gives it the goals it trained on
        env_cfg = cfg.env
    env_cfg = dataclasses.replace(env_cfg, physics=physics or cfg.env.physics)
    for flag, field in (
        ("--push-speed", "push_speed"),
        ("--reset-noise", "reset_noise"),
        ("--hold-steps", "goal_hold_steps"),
    ):
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            try:
                env_cfg = dataclasses.replace(env_cfg, **{field: value})
            except ValueError as e:
                raise ValueError(f"{flag}: {e}") from None
    stage = config_lib.StageConfig(task=task, total_steps=1)
    env = training.stage_env(dataclasses.replace(cfg, env=env_cfg), stage)
    if args.goals and env.task.survive:
        raise ValueError(
            f"--goals: task {task} has no goal to replace (success is lasting the episode); "
            "pass --task custom to reach these goals"
        )
    pol.check_env(env)
    rules = {"mirror": args.mirror or pol.mirror, "stand": args.stand or pol.stand}
    return dataclasses.replace(pol, **rules), env


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; anything else raises ``ValueError`` naming it."""
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = (0, 0)
    if not sep or min(size) < 1 or max(size) > 4096:
        raise ValueError(f"--size {text!r} must be WIDTHxHEIGHT in pixels, e.g. 640x480")
    return size


def _render(args: argparse.Namespace) -> int:
    from bipedrl import render

    width, height = parse_size(args.size)
    if args.out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"-o {args.out}: the video must end in .mp4 or .gif")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps={args.max_steps} must be >= 1")
    try:
        render.select_gl_backend()
    except RuntimeError as e:
        raise ValueError(str(e)) from None
    pol, env = _policy_and_env(args)
    frames, episodes = render.render_policy(
        env,
        pol,
        episodes=args.episodes,
        seed=args.seed,
        width=width,
        height=height,
        max_steps=args.max_steps,
        progress=not args.quiet,
    )
    path = render.write_video(args.out, frames)
    wins = sum(e.success for e in episodes)
    print(f"{path}: {len(frames)} frames, {len(episodes)} episodes, {wins} reached the goal")
    return 0


def _eval(args: argparse.Namespace) -> int:
    import jax

    from bipedrl import evaluate

    pol, env = _policy_and_env(args)
    run = jax.jit(evaluate.make_evaluator(env, pol.q_function(), args.episodes))
    n = args.episodes * evaluate.num_goals(env)
    print(f"evaluating {n} episodes of {env.cfg.task} in one batch ...", file=sys.stderr)
    t0 = time.perf_counter()
    out = jax.device_get(run(pol.params, jax.random.PRNGKey(args.seed)))
    print(f"done in {time.perf_counter() - t0:.1f} s (compilation included)", file=sys.stderr)
    figures = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in out.items()}
    goals = env.task.goals.astype(float).round(6).tolist()
    figures = {
        "policy": str(args.policy),
        "robot": env.cfg.robot,
        "task": env.cfg.task,
        "goals": goals,
        "mirror": pol.mirror,
        "stand": pol.stand,
        "networks": pol.networks,
        "seed": args.seed,
        "physics": dataclasses.asdict(env.cfg.physics),
        "push_speed": env.cfg.push_speed,
        "reset_noise": env.cfg.reset_noise,
        "goal_hold_steps": env.cfg.goal_hold_steps,
        **figures,
    }
    figures["episodes"] = int(figures["episodes"])
    for key in ("success", "fall"):  # 95 % intervals: what the episode count can tell apart
        low, high = evaluate.wilson_interval(figures[f"{key}_rate"], figures["episodes"])
        figures[f"{key}_ci95"] = [round(low, 4), round(high, 4)]
    if args.json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            print(f"{k:>22}: {v:.4g}" if isinstance(v, float) else f"{k:>22}: {v}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from bipedrl import policy

    figures = None
    if args.figures is not None:
        try:
            figures = json.loads(args.figures.read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"--figures {args.figures}: not a readable JSON file ({e})") from e
        if not isinstance(figures, dict):
            raise ValueError(f"--figures {args.figures}: must hold a JSON object")
    try:
        dest = policy.export_policy(
            args.run,
            args.dest,
            figures,
            args.stage,
            args.mirror,
            members=args.member,
            stand=args.stand,
        )
    except FileExistsError as e:
        raise ValueError(str(e)) from None
    pol = policy.load_policy(dest)
    rules = f"mirror {pol.mirror}, stand {pol.stand}"
    print(f"{dest}: {pol.robot} {pol.task}, {pol.networks} network(s), {rules}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from bipedrl import plotting

    out = args.out or args.runs[0] / "curves.png"
    print(plotting.plot_runs(args.runs, out))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from bipedrl import bench

    bench.run(args)
    return 0


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv`` (default: ``sys.argv[1:]``), taking ``--goals -0.5,0,0`` as a value.

    argparse reads a word that starts with ``-`` and is not a plain number as an option, so
    a goal list that begins behind the robot would be refused; it is joined to its option
    (``--goals=-0.5,0,0``) first.
    """
    words: list[str] = []
    for word in sys.argv[1:] if argv is None else argv:
        if words and words[-1] == "--goals" and re.match(r"-[\d.]", word):
            words[-1] = f"--goals={word}"
        else:
            words.append(word)
    return _parser().parse_args(words)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bipedrl`` command."""
    args = _parse(argv)
    from bipedrl.training import NonFiniteError

    handlers = {
        "train": _train,
        "eval": _eval,
        "render": _render,
        "export": _export,
        "plot": _plot,
        "bench": _bench,
    }
    try:
        return handlers[args.command](args)
    except NonFiniteError as e:
        print(f"bipedrl: error: {e}", file=sys.stderr)
        return 3
    except (ValueError, FileNotFoundError) as e:
        print(f"bipedrl: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "bipedrl: interrupted (a training run keeps its latest checkpoint; continue it "
            "with --resume)",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
