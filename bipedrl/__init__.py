"""bipedrl: deep Q-learning for an under-actuated biped in MuJoCo MJX.

Quick start::

    import bipedrl
    env = bipedrl.make_env("biped4", "front")
"""

from bipedrl._mjx import mjx  # noqa: F401  (first: keeps MJX import chatter off stdout)
from bipedrl.config import TrainConfig
from bipedrl.env import BipedEnv, make_env
from bipedrl.policy import Policy, load_policy
from bipedrl.robots import ROBOTS, robot_xml
from bipedrl.tasks import TASKS
from bipedrl.training import train

__all__ = [
    "ROBOTS",
    "TASKS",
    "BipedEnv",
    "Policy",
    "TrainConfig",
    "load_policy",
    "make_env",
    "robot_xml",
    "train",
]
__version__ = "0.1.0"
