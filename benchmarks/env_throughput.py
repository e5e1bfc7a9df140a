"""Environment throughput, MJX against MuJoCo's C engine: a script for ``bipedrl bench``.

The benchmark lives in :mod:`bipedrl.bench` (see its docstring); this script runs the same
program with the same options::

    python benchmarks/env_throughput.py --out bench_env.json           # GPU: full sweep
    python benchmarks/env_throughput.py --quick                        # CPU smoke test (CI)
"""

from bipedrl.bench import main

if __name__ == "__main__":
    main()
