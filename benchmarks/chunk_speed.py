"""Seconds per training chunk of the biped on this machine's default device, for comparing two
versions of the trainer side by side (the sharded chunk against the one before it).

Runs against whichever ``bipedrl`` is importable, so point ``PYTHONPATH`` at each checkout in
turn; the script accepts the trainer's API before and after ``make_chunk`` took a mesh::

    git worktree add /tmp/before 25b8609
    for i in 1 2; do
      PYTHONPATH=/tmp/before python benchmarks/chunk_speed.py --label before
      PYTHONPATH=. python benchmarks/chunk_speed.py --label after
    done

Prints one JSON line: compile seconds, and the best and median seconds of ``--chunks`` timed
chunks after the buffer is past ``learning_starts``.
"""

from __future__ import annotations

import argparse
import inspect
import json
import statistics
import time

import jax
import numpy as np

from bipedrl import config, dqn, training


def main(argv: list[str] | None = None) -> dict:
    """Time the chunk and print (and return) the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--label", default="")
    p.add_argument("--robot", default="biped4")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--chunk-steps", type=int, default=32)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--chunks", type=int, default=6)
    args = p.parse_args(argv)
    cfg = config.with_overrides(
        config.preset("gpu"),
        [
            "stages=[]",
            "env.task=front",
            f"env.robot={args.robot}",
            f"loop.num_envs={args.envs}",
            f"loop.chunk_steps={args.chunk_steps}",
            f"dqn.batch_size={args.batch}",
            "dqn.random_steps=0",
            "replay.capacity=65536",
            f"loop.total_steps={args.envs * args.chunk_steps * 100}",
            f"loop.eval_every={args.envs * args.chunk_steps * 100}",
        ],
    )
    stage = cfg.stage_plan()[0]
    env = training.stage_env(cfg, stage)
    sharded = "axis_name" in inspect.signature(dqn.make_learner).parameters
    extra = {"axis_name": "data"} if sharded else {}
    learner = dqn.make_learner(cfg.dqn, env.num_actions, env.motors, **extra)
    chunk = training.make_chunk(env, learner, cfg, stage, False)
    key = jax.random.PRNGKey(0)
    if sharded:
        state = training.init_state(env, learner, cfg, key)
    else:  # the trainer before the mesh also took an optional starting learner state
        state = training.init_state(env, None, learner, cfg, key)
    teacher = np.zeros((), np.float32)
    t = time.perf_counter()
    state, m = chunk.run(state, teacher)
    jax.block_until_ready(state)
    compile_s = time.perf_counter() - t
    state, m = chunk.run(state, teacher)  # past learning_starts: every step updates
    times = []
    for _ in range(args.chunks):
        t = time.perf_counter()
        state, m = chunk.run(state, teacher)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t)
    assert float(m["updated"]) == args.chunk_steps
    result = {
        "label": args.label,
        "sharded_chunk": sharded,
        "device": str(jax.devices()[0]),
        "envs": args.envs,
        "chunk_steps": args.chunk_steps,
        "first_chunk_s": compile_s,
        "best_chunk_s": min(times),
        "median_chunk_s": statistics.median(times),
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
