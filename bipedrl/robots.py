"""The robots: MJCF files in ``assets/`` and the static facts the environment needs about them.

Every robot's MJCF follows the same naming contract, so nothing else in the package hard-codes
an id:

* body ``torso`` carries the free joint; geoms of the torso and feet are the only ones that
  collide with the floor;
* sites ``right_foot`` and ``left_foot`` sit at the centre of each sole; each foot's box geom
  (``r_foot``, ``l_foot``) and its sole spheres (``r_sole0..3``, ``l_sole0..3``, the ones that
  collide) share the underside's height, so either can carry the contacts;
* ``<actuator>`` lists one position actuator per motor, in motor order (the order of
  :mod:`bipedrl.actions`), each driving one hinge joint whose range bounds its target;
* keyframe ``stand`` holds the standing pose (``qpos``) and its targets (``ctrl``).
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from bipedrl import _validate

if TYPE_CHECKING:  # env_config imports this module, so the class is imported where it is used
    from bipedrl.env_config import PhysicsOptions

#: Seconds of simulated time per action (the paper's 0.1 s).
ACTION_SECONDS = 0.1


@dataclasses.dataclass(frozen=True)
class RobotParams:
    """Per-robot constants that are not part of the MJCF.

    Attributes:
        action_step: change of a motor's target per +1/-1 action, in radians.
        fall_height: the robot has fallen when the torso centre drops below this, in metres.
        fall_tilt_deg: ... or when the torso tilts further than this from upright, in degrees.
        foot_lift: a foot counts as off the ground when its sole site is higher, in metres.
    """

    action_step: float
    fall_height: float
    fall_tilt_deg: float
    foot_lift: float


#: Robot name -> constants. The MJCF file is ``assets/<name>.xml``.
ROBOT_PARAMS: dict[str, RobotParams] = {
    "biped4": RobotParams(action_step=0.1, fall_height=0.18, fall_tilt_deg=50.0, foot_lift=0.012),
    "biped6": RobotParams(action_step=0.1, fall_height=0.18, fall_tilt_deg=50.0, foot_lift=0.012),
}

#: Names of the shipped robots.
ROBOTS: tuple[str, ...] = tuple(ROBOT_PARAMS)

#: ``PhysicsOptions.solver`` -> MuJoCo's constraint solver.
_SOLVERS: dict[str, mujoco.mjtSolver] = {
    "newton": mujoco.mjtSolver.mjSOL_NEWTON,
    "cg": mujoco.mjtSolver.mjSOL_CG,
}


def _assets_dir() -> pathlib.Path:
    installed = pathlib.Path(__file__).parent / "assets"
    return installed if installed.is_dir() else pathlib.Path(__file__).parent.parent / "assets"


def robot_xml(name: str) -> pathlib.Path:
    """Path of the MJCF file of robot ``name`` (works from the source tree and when installed)."""
    _validate.choice("robot", name, ROBOTS)
    return _assets_dir() / f"{name}.xml"


@dataclasses.dataclass(frozen=True, eq=False)
class RobotSpec:
    """Static description of a robot, with every MJCF name resolved to an id once.

    Arrays are NumPy (host constants baked into traced code). Angles in radians, lengths in
    metres.

    Attributes:
        name: robot name.
        model: the compiled ``mujoco.MjModel``.
        params: the robot's :class:`RobotParams`.
        motors: number of motors ``M``.
        substeps: physics steps per 0.1 s action (``model.opt.timestep`` is 0.1 s / substeps).
        qpos_adr: ``(M,)`` qpos address of each motor's joint.
        dof_adr: ``(M,)`` dof address of each motor's joint.
        ctrl_low, ctrl_high: ``(M,)`` joint range, which clips each target.
        stand_qpos: ``(nq,)`` standing pose.
        stand_ctrl: ``(M,)`` standing targets.
        torso_id: body id of the torso.
        foot_site_ids: ``(2,)`` site ids of the right and left foot.
        stand_height: torso height when standing, metres.
    """

    name: str
    model: mujoco.MjModel
    params: RobotParams
    motors: int
    substeps: int
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    ctrl_low: np.ndarray
    ctrl_high: np.ndarray
    stand_qpos: np.ndarray
    stand_ctrl: np.ndarray
    torso_id: int
    foot_site_ids: np.ndarray
    stand_height: float


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, xml: pathlib.Path) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"{xml}: no {kind.name[6:].lower()} named {name!r} (see bipedrl.robots)")
    return i


def load(name: str, physics: PhysicsOptions | None = None) -> RobotSpec:
    """Load robot ``name`` with ``physics`` applied, and resolve its names to ids.

    Cached: one model per robot and distinct physics options per process (the default and
    ``PhysicsOptions()`` share one).

    Args:
        name: one of :data:`ROBOTS`.
        physics: a :class:`bipedrl.env_config.PhysicsOptions` whose non-zero fields replace the
            MJCF's ``timestep`` (as ``0.1 s / substeps``), ``iterations`` and
            ``ls_iterations``, whose ``solver`` other than ``"mjcf"`` replaces its constraint
            solver, whose ``soles="box"`` moves each foot's floor contact from its
            sole spheres to its box, and whose ``torso_contacts=False`` stops the torso
            colliding; ``None`` keeps the MJCF's.

    Raises:
        ValueError: an unknown robot, or ``physics`` not a ``PhysicsOptions``.
    """
    from bipedrl.env_config import PhysicsOptions

    if physics is None:
        physics = PhysicsOptions()
    if not isinstance(physics, PhysicsOptions):
        raise ValueError(f"physics={physics!r} must be a bipedrl.env_config.PhysicsOptions")
    return _load(name, physics)


def _compile(xml: pathlib.Path, physics: PhysicsOptions) -> mujoco.MjModel:
    """The MJCF compiled with ``physics``'s contact choices (``soles``, ``torso_contacts``).

    Contacts are changed in the spec, before compiling, so that MuJoCo's per-body collision
    filters and bounding volumes agree with them.
    """
    if physics.soles == "spheres" and physics.torso_contacts:
        return mujoco.MjModel.from_xml_path(str(xml))
    spec = mujoco.MjSpec.from_file(str(xml))
    if physics.soles == "box":
        for side in ("r", "l"):
            spheres = [spec.geom(f"{side}_sole{i}") for i in range(4)]
            box = spec.geom(f"{side}_foot")
            if box is None or None in spheres:
                raise ValueError(
                    f"{xml}: no geom {side}_foot or {side}_sole0..3 (see bipedrl.robots)"
                )
            box.contype, box.conaffinity = spheres[0].contype, spheres[0].conaffinity
            for sphere in spheres:
                sphere.contype = sphere.conaffinity = 0
    if not physics.torso_contacts:
        for geom in spec.body("torso").geoms:
            geom.contype = geom.conaffinity = 0
    return spec.compile()


@functools.cache
def _load(name: str, physics: PhysicsOptions) -> RobotSpec:
    xml = robot_xml(name)
    model = _compile(xml, physics)
    if physics.substeps:
        model.opt.timestep = ACTION_SECONDS / physics.substeps
    if physics.iterations:
        model.opt.iterations = physics.iterations
    if physics.ls_iterations:
        model.opt.ls_iterations = physics.ls_iterations
    if physics.solver != "mjcf":
        model.opt.solver = _SOLVERS[physics.solver]
    torso = _id(model, mujoco.mjtObj.mjOBJ_BODY, "torso", xml)
    feet = np.array(
        [_id(model, mujoco.mjtObj.mjOBJ_SITE, s, xml) for s in ("right_foot", "left_foot")]
    )
    key = _id(model, mujoco.mjtObj.mjOBJ_KEY, "stand", xml)
    joints = model.actuator_trnid[:, 0]
    substeps = round(ACTION_SECONDS / model.opt.timestep)
    if abs(substeps * model.opt.timestep - ACTION_SECONDS) > 1e-9:
        raise ValueError(f"{xml}: timestep {model.opt.timestep} does not divide {ACTION_SECONDS} s")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return RobotSpec(
        name=name,
        model=model,
        params=ROBOT_PARAMS[name],
        motors=model.nu,
        substeps=substeps,
        qpos_adr=model.jnt_qposadr[joints].copy(),
        dof_adr=model.jnt_dofadr[joints].copy(),
        ctrl_low=model.jnt_range[joints, 0].copy(),
        ctrl_high=model.jnt_range[joints, 1].copy(),
        stand_qpos=model.key_qpos[key].copy(),
        stand_ctrl=model.key_ctrl[key].copy(),
        torso_id=torso,
        foot_site_ids=feet,
        stand_height=float(data.xpos[torso, 2]),
    )
