"""Import MJX once with its import-time chatter kept off stdout.

``mujoco.mjx`` prints "Failed to import warp" to stdout when the optional Warp backend is
absent, which would corrupt ``--json`` output; every module imports ``mjx`` from here.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

__all__ = ["mjx"]
