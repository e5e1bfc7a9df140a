"""The robot models: naming contract, standing pose and stability under the hold action."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bipedrl import actions, reference, robots
from bipedrl.env_config import PhysicsOptions, parse_physics

MOTORS = {"biped4": 4, "biped6": 6}


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_naming_contract(robot: str) -> None:
    spec = robots.load(robot)
    model = spec.model
    assert spec.motors == MOTORS[robot]
    assert spec.substeps * model.opt.timestep == pytest.approx(robots.ACTION_SECONDS)
    assert np.all(spec.ctrl_low <= spec.stand_ctrl) and np.all(spec.stand_ctrl <= spec.ctrl_high)
    assert np.all(spec.ctrl_low < spec.ctrl_high)
    # Actuators are named after the hinge joints they drive, in motor order.
    for i in range(model.nu):
        j = model.actuator_trnid[i, 0]
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) == mujoco.mj_id2name(
            model, mujoco.mjtObj.mjOBJ_JOINT, j
        )
    # Free joint on the torso; a floor plane.
    assert model.jnt_type[model.body_jntadr[spec.torso_id]] == mujoco.mjtJoint.mjJNT_FREE
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    # Feet lateral separation at stand within the paper's 6-40 cm; right foot on -y.
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    right, left = data.site_xpos[spec.foot_site_ids]
    assert right[1] < left[1]
    assert 0.06 <= left[1] - right[1] <= 0.40
    assert abs(right[2]) < 0.005 and abs(left[2]) < 0.005
    assert spec.stand_height > spec.params.fall_height + 0.05


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_only_feet_and_torso_touch_the_floor(robot: str) -> None:
    spec = robots.load(robot)
    model = spec.model
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    # The feet are the bodies carrying the sole sites; their contact geoms are the four sole
    # spheres (the foot box is visual only, see docs/robots.md).
    feet = {int(model.site_bodyid[s]) for s in spec.foot_site_ids}
    colliding = []
    for g in range(model.ngeom):
        if g == floor:
            continue
        hits = (model.geom_contype[g] & model.geom_conaffinity[floor]) or (
            model.geom_contype[floor] & model.geom_conaffinity[g]
        )
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if hits:
            colliding.append(name)
            body = int(model.geom_bodyid[g])
            assert body == spec.torso_id or body in feet, name
            if body in feet:
                assert int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE), name
        allowed = (
            mujoco.mjtGeom.mjGEOM_BOX,
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            mujoco.mjtGeom.mjGEOM_SPHERE,
        )
        assert int(model.geom_type[g]) in {int(t) for t in allowed}, name
    soles = {f"{side}_sole{k}" for side in "rl" for k in range(4)}
    assert soles <= set(colliding), sorted(soles - set(colliding))


@pytest.mark.parametrize("robot", robots.ROBOTS)
@pytest.mark.parametrize("seed", [None, 0, 1])
def test_hold_stands_still(robot: str, seed: int | None) -> None:
    spec = robots.load(robot)
    qpos0 = spec.stand_qpos.copy()
    if seed is not None:  # the environment's reset noise on the joint angles
        rng = np.random.default_rng(seed)
        qpos0[spec.qpos_adr] += rng.uniform(-0.02, 0.02, spec.motors)
    hold = np.full(500, actions.hold(spec.motors))
    traj = reference.rollout(robot, hold, qpos0)
    assert not traj.fallen.any()
    drift = np.linalg.norm(traj.torso_pos - spec.stand_qpos[:3], axis=1)
    assert drift.max() < 0.03
    assert np.degrees(traj.tilt.max()) < 5.0


MJCF_OPTION = {"timestep": 0.02, "substeps": 5, "iterations": 4, "ls_iterations": 6}


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_default_physics_keeps_the_mjcf_option(robot: str) -> None:
    spec = robots.load(robot)
    assert robots.load(robot, PhysicsOptions()) is spec, "one cached model for the default"
    assert spec.model.opt.timestep == MJCF_OPTION["timestep"]
    assert spec.substeps == MJCF_OPTION["substeps"]
    assert spec.model.opt.iterations == MJCF_OPTION["iterations"]
    assert spec.model.opt.ls_iterations == MJCF_OPTION["ls_iterations"]


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_physics_options_override_the_mjcf_option(robot: str) -> None:
    spec = robots.load(robot, PhysicsOptions(substeps=10, iterations=2, ls_iterations=3))
    assert spec.substeps == 10
    assert spec.model.opt.timestep == pytest.approx(0.01)
    assert spec.model.opt.iterations == 2
    assert spec.model.opt.ls_iterations == 3
    # One field at a time: the others stay the MJCF's, and the default model is untouched.
    only = robots.load(robot, PhysicsOptions(iterations=1))
    assert only.substeps == 5 and only.model.opt.ls_iterations == 6
    assert only.model.opt.iterations == 1
    assert robots.load(robot).model.opt.iterations == MJCF_OPTION["iterations"]
    # A timestep that does not divide 0.1 s exactly in binary still gives whole substeps.
    odd = robots.load(robot, PhysicsOptions(substeps=3))
    assert odd.substeps == 3 and odd.substeps * odd.model.opt.timestep == pytest.approx(0.1)


def test_bad_soles_name_the_field_and_the_choices() -> None:
    with pytest.raises(ValueError, match=r"env\.physics\.soles='boxes'.*'spheres', 'box'"):
        PhysicsOptions(soles="boxes")


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_solver_option_replaces_the_mjcf_solver(robot: str) -> None:
    assert robots.load(robot).model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON, "the MJCF's"
    assert robots.load(robot, PhysicsOptions(solver="newton")).model.opt.solver == (
        mujoco.mjtSolver.mjSOL_NEWTON
    )
    cg = robots.load(robot, parse_physics("solver=cg,iterations=8"))
    assert cg.model.opt.solver == mujoco.mjtSolver.mjSOL_CG and cg.model.opt.iterations == 8
    with pytest.raises(ValueError, match=r"env\.physics\.solver='pgs'.*'mjcf', 'newton', 'cg'"):
        PhysicsOptions(solver="pgs")


@pytest.mark.parametrize("field", ["substeps", "iterations", "ls_iterations"])
@pytest.mark.parametrize("value", [-1, 2.0, True, 1001])
def test_bad_physics_options_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"env\.physics\.{field}="):
        PhysicsOptions(**{field: value})


@pytest.mark.parametrize("robot", robots.ROBOTS)
def test_box_soles_move_the_feet_contacts_to_the_boxes(robot: str) -> None:
    spheres = robots.load(robot)
    box = robots.load(robot, PhysicsOptions(soles="box"))
    assert box is not spheres and box.model.opt.iterations == MJCF_OPTION["iterations"]

    def contacts_after_a_second(spec: robots.RobotSpec) -> tuple[set[str], float]:
        data = mujoco.MjData(spec.model)
        mujoco.mj_resetDataKeyframe(spec.model, data, 0)
        for _ in range(50):
            mujoco.mj_step(spec.model, data)
        names = {
            mujoco.mj_id2name(spec.model, mujoco.mjtObj.mjOBJ_GEOM, int(g))
            for c in data.contact[: data.ncon]
            for g in (c.geom1, c.geom2)
        }
        return names - {"floor"}, float(data.xpos[spec.torso_id, 2])

    names, height = contacts_after_a_second(box)
    assert names == {"r_foot", "l_foot"}, "only the boxes touch the floor"
    assert height == pytest.approx(spheres.stand_height, abs=0.005), "it stands on them"
    names, height = contacts_after_a_second(spheres)
    assert names == {f"{side}_sole{i}" for side in "rl" for i in range(4)}
    assert height == pytest.approx(spheres.stand_height, abs=0.005)


def test_parse_physics_reads_the_command_line_form() -> None:
    assert parse_physics("mjcf") == PhysicsOptions()
    assert parse_physics("substeps=20, iterations=8") == PhysicsOptions(20, 8, 0)
    assert parse_physics("soles=box,substeps=10,torso_contacts=0") == PhysicsOptions(
        substeps=10, soles="box", torso_contacts=False
    )
    assert parse_physics("torso_contacts=true") == PhysicsOptions()
    bad_variants = ("substep=2", "substeps", "substeps=two", "iterations=-1", "soles=boxes")
    for bad in (*bad_variants, "torso_contacts=no"):
        with pytest.raises(ValueError, match="substep|iterations|soles|torso_contacts"):
            parse_physics(bad)


def test_load_refuses_what_is_not_physics_options() -> None:
    with pytest.raises(ValueError, match="physics=.*PhysicsOptions"):
        robots.load("biped4", {"substeps": 10})


def test_reference_rollout_takes_the_physics_options() -> None:
    physics = PhysicsOptions(substeps=10)
    hold = np.full(20, actions.hold(4))
    fine = reference.rollout("biped4", hold, physics=physics)
    default = reference.rollout("biped4", hold)
    assert not fine.fallen.any() and np.isfinite(fine.qpos).all()
    # Ten substeps of 0.01 s settle the stance differently from five of 0.02 s.
    assert not np.allclose(fine.qpos, default.qpos, atol=1e-9)
