"""Which CPU batch sizes of the environment hang in jaxlib 0.10's batched LAPACK kernels.

Each probe steps ``N`` environments of a robot for a few actions (zero actions) in a fresh
process, with a plain ``jax.vmap`` or, with ``--chunked``, through
``bipedrl.batching.vmap_envs`` at the robot's ``cpu_limit``, and reports whether it finished
within ``--timeout`` seconds (compilation included). A hung probe is killed; nothing is left
behind. The thresholds quoted in ``bipedrl/batching.py`` and ``docs/design.md`` come from

    python benchmarks/cpu_batch_hang.py --robot biped4 --envs 600 608 --actions 20
    python benchmarks/cpu_batch_hang.py --robot biped6 --envs 347 384 --actions 20
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Sequence

import bipedrl

#: The probe run in a fresh process: argv is robot, envs, actions, chunked (0 or 1).
PROBE = """
import sys
import jax, jax.numpy as jnp
import bipedrl
from bipedrl.batching import cpu_limit, vmap_envs
robot, n, actions, chunked = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
env = bipedrl.make_env(robot, "front")
batch = (lambda f: vmap_envs(f, cpu_limit(env))) if chunked else jax.vmap
step = batch(env.step)

@jax.jit
def run(key):
    s = batch(env.reset)(jax.random.split(key, n))
    a = jnp.zeros((n,), jnp.int32)
    s = jax.lax.fori_loop(0, actions, lambda i, s: step(s, a), s)
    return jnp.isfinite(s.reward).all()

assert bool(run(jax.random.PRNGKey(0))), "non-finite reward"
print("ok")
"""


def probe(robot: str, n: int, actions: int, chunked: bool, timeout: float) -> dict:
    """One probe: ``{"robot", "envs", "actions", "chunked", "result", "wall_s"}``, where
    ``result`` is ``ran``, ``hung`` (no result within ``timeout`` s) or ``failed: ...``."""
    args = [sys.executable, "-c", PROBE, robot, str(n), str(actions), str(int(chunked))]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        result = "hung"
    else:
        ok = proc.returncode == 0 and proc.stdout.strip().endswith("ok")
        result = "ran" if ok else f"failed: {proc.stderr.strip()[-500:]}"
    row = {"robot": robot, "envs": n, "actions": actions, "chunked": chunked}
    return {**row, "result": result, "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv: Sequence[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", choices=bipedrl.ROBOTS, default="biped4")
    p.add_argument("--envs", type=int, nargs="+", required=True, help="batch sizes to probe")
    p.add_argument("--actions", type=int, default=20, help="actions per probe (default 20)")
    p.add_argument("--chunked", action="store_true", help="through batching.vmap_envs")
    p.add_argument("--timeout", type=float, default=90.0, help="seconds before 'hung'")
    a = p.parse_args(argv)
    if min(a.envs) < 1 or a.actions < 1 or a.timeout <= 0:
        p.error("--envs and --actions must be >= 1 and --timeout > 0")
    rows = []
    for n in a.envs:
        rows.append(probe(a.robot, n, a.actions, a.chunked, a.timeout))
        print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    main()
