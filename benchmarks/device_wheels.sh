#!/usr/bin/env bash
# The wheels a device call carries (`.whl`, named in its `carry`), small enough that the working
# tree with docs/img and docs/data stays under the 64 MiB a call takes:
#   1. ../shared/device/fetch-wheels.sh, pinned to this virtual environment's versions (so run
#      it with the project's venv active: without it the fallback pins mujoco 4.0.1), with
#      gymnasium and the two packages it imports that the device lacks (cloudpickle,
#      farama-notifications): benchmarks/train_throughput.py's host-side baseline steps the
#      Gymnasium wrapper;
#   2. mujoco_core removed: that script adds it for mujoco 4, and with mujoco 3.17 it would
#      install over the mujoco package;
#   3. the wheels removed that no command run on the device imports (session 32, when the tree
#      had grown past the limit): pyopengl and glfw (mujoco's rendering and viewer), flask,
#      flask-cors, blinker and itsdangerous (brax's web viewer);
#   4. mujoco's wheel (27 MB) rewritten without the interactive viewer's extension modules
#      (mujoco/experimental, _simulate, _render_filament; about 18 MB), and mujoco-mjx's (7 MB)
#      without its test models (mujoco/mjx/test_data, about 6 MB; session 32), which neither
#      training, evaluation, the benchmarks nor `mujoco.rollout` import.
#
#   bash benchmarks/device_wheels.sh        # from the project root
set -euo pipefail
[[ -n ${VIRTUAL_ENV:-} ]] || { echo "activate the project's virtual environment first"; exit 1; }
extra=$(python3 -c "import importlib.metadata as m
print(' '.join(f'{n}=={m.version(n)}' for n in ('gymnasium', 'cloudpickle', 'farama-notifications')))")
bash ../shared/device/fetch-wheels.sh $extra
rm -f .whl/mujoco_core-*.whl .whl/{pyopengl,glfw,flask,flask_cors,blinker,itsdangerous}-*.whl
python3 - <<'EOF'
import pathlib
import zipfile

# What each wheel loses: no import of training, evaluation, the benchmarks or mujoco.rollout
# reaches these.
DROP = {
    "mujoco-[0-9]*.whl": ("mujoco/experimental/", "mujoco/_simulate.", "mujoco/_render_filament."),
    "mujoco_mjx-[0-9]*.whl": ("mujoco/mjx/test_data/",),
}
for pattern, drop in DROP.items():
    (wheel,) = pathlib.Path(".whl").glob(pattern)
    slim = wheel.with_suffix(".slim")
    with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(slim, "w", zipfile.ZIP_DEFLATED) as dst:
        kept = [i for i in src.infolist() if not i.filename.startswith(drop)]
        names = {i.filename for i in kept}
        for info in kept:
            data = src.read(info)
            if info.filename.endswith(".dist-info/RECORD"):
                rows = data.decode().splitlines()
                data = "".join(f"{r}\n" for r in rows if r.split(",")[0] in names).encode()
            dst.writestr(info, data)
    before, after = wheel.stat().st_size, slim.stat().st_size
    slim.replace(wheel)
    print(f"{wheel.name}: {before / 2**20:.1f} -> {after / 2**20:.1f} MiB")
EOF
du -sh .whl
