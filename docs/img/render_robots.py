"""Render a picture of each robot at its standing pose into ``docs/img/<robot>.png``.

Run from the repository root (needs an off-screen OpenGL: OSMesa or EGL)::

    MUJOCO_GL=osmesa python docs/img/render_robots.py
"""

from __future__ import annotations

import pathlib

import mujoco
import numpy as np

from bipedrl import robots

OUT = pathlib.Path(__file__).parent


def render(robot: str, width: int = 640, height: int = 480) -> np.ndarray:
    """Image ``(height, width, 3)`` uint8 of ``robot`` standing, seen by its ``front`` camera."""
    spec = robots.load(robot)
    data = mujoco.MjData(spec.model)
    mujoco.mj_resetDataKeyframe(spec.model, data, 0)
    mujoco.mj_forward(spec.model, data)
    with mujoco.Renderer(spec.model, height, width) as renderer:
        renderer.update_scene(data, camera="front")
        return renderer.render()


def main() -> None:
    from PIL import Image

    for robot in robots.ROBOTS:
        path = OUT / f"{robot}.png"
        Image.fromarray(render(robot)).save(path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
