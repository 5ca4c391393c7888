"""MuJoCo's rigid 1 ms step of a robot package's arm, timed for the plant
benchmark's ratio (`sim-plant/benches/vs-mujoco`).

The arm is built from the package's own URDF (links, inertias, joints) with
the package's rotor inertias as MuJoCo joint armature, so it is the rigid
limit of Pliant's plant (`switches.rigid`, rotor inertia on). Options: Euler
integrator, 1 ms time step, no contacts (the URDF has no collision geometry),
no joint damping or friction. The arm rests at the package's home pose, held
by a constant generalized force equal to its gravity torque there, the way a
controller would hold it.

Prints one JSON object: {"mujoco": version, "us_per_step": best of the
repeats, "steps": per repeat, "repeats": n}.

With --table, the package's contact spheres (`[[plant.contact_sphere]]`)
become sphere geoms of their links and a table (a 30 x 30 x 10 cm box under
the end frame) cuts 5 mm into the lowest sphere of the end frame's body, which the arm presses down on with --press N
(a constant generalized force J_p^T F added to the gravity torque at home):
the timing then includes MuJoCo's collision detection and contact solver.

With --static-press N, nothing is timed: one sphere of 3 cm on the end frame,
a plane 1 mm below it at --q0, and a law recomputed every step,
tau = qfrc_bias + J_p^T (0, 0, -N) - 2 qvel, until the arm rests; prints
{"mujoco": version, "normal_force": the contacts' summed normal force, N,
"max_speed": rad/s at the end}. Pliant's plant gives its figure for the same
press in sim-plant/tests/contact.rs (a_known_torque_presses_with_its_force).
"""

import argparse
import json
import pathlib
import time
import tomllib

import mujoco
import numpy as np


def urdf_model(package: pathlib.Path, robot: dict) -> mujoco.MjModel:
    urdf = (package / robot["robot"]["urdf"]).read_text()
    # MuJoCo reads compiler options from a <mujoco> element inside <robot>.
    urdf = urdf.replace(
        "</robot>",
        '<mujoco><compiler angle="radian" discardvisual="true" '
        'fusestatic="false" balanceinertia="false"/></mujoco></robot>',
    )
    return mujoco.MjModel.from_xml_string(urdf)


def with_geoms(
    model: mujoco.MjModel, spheres: list, plane_z: float, table_xy: list | None = None
) -> mujoco.MjModel:
    """The model again from its MJCF, each (body, centre, radius) a sphere
    geom of its body and, in the world, a plane at z = plane_z or, with
    table_xy, a 30 x 30 x 10 cm box there whose top is at plane_z."""
    path = pathlib.Path("/tmp") / f"pliant-mujoco-{id(model)}.xml"
    mujoco.mj_saveLastXML(str(path), model)
    spec = mujoco.MjSpec.from_file(str(path))
    path.unlink()
    for body, centre, radius in spheres:
        b = spec.body(body)
        if b is None:
            raise SystemExit(f"contact sphere on {body!r}: no such MuJoCo body")
        # The arm's spheres touch the plane only, not each other (Pliant
        # has no self-collision): contype 1, conaffinity 0 against the
        # plane's 0 and 1.
        b.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[radius, 0, 0],
            pos=centre,
            contype=1,
            conaffinity=0,
        )
    if table_xy is None:
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[2.0, 2.0, 0.1],
            pos=[0.0, 0.0, plane_z],
            contype=0,
            conaffinity=1,
        )
    else:
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.15, 0.15, 0.05],
            pos=[table_xy[0], table_xy[1], plane_z - 0.05],
            contype=0,
            conaffinity=1,
        )
    return spec.compile()


def build(
    package: pathlib.Path,
    table: bool = False,
    spheres: list | None = None,
    plane_z: float = 0.0,
    table_xy: list | None = None,
) -> tuple[mujoco.MjModel, np.ndarray]:
    robot = tomllib.loads((package / "robot.toml").read_text())
    model = urdf_model(package, robot)
    if table:
        if spheres is None:
            spheres = [
                (s["link"], s["center"], s["radius"]) for s in robot["plant"]["contact_sphere"]
            ]
        model = with_geoms(model, spheres, plane_z, table_xy)
    model.opt.timestep = 0.001
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    if not table:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    joints = robot["plant"]["joint"]
    if len(joints) != model.nv:
        raise SystemExit(
            f"robot.toml has {len(joints)} [[plant.joint]], MuJoCo built {model.nv} dofs"
        )
    for j in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j["name"])
        if jid < 0:
            raise SystemExit(f"joint {j['name']!r} of robot.toml is not in the MuJoCo model")
        model.dof_armature[model.jnt_dofadr[jid]] = j["rotor_inertia"]
        model.dof_damping[model.jnt_dofadr[jid]] = 0.0
        model.dof_frictionloss[model.jnt_dofadr[jid]] = 0.0
    home = np.array(robot["robot"]["home"], dtype=float)
    return model, home


def end_body(model: mujoco.MjModel, robot: dict) -> int:
    name = robot["robot"].get("end_frame", "end_effector_link")
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if b < 0:
        raise SystemExit(f"end frame {name!r} is not a MuJoCo body")
    return b


def press_torque(model, data, body: int, force: float) -> np.ndarray:
    """J_p^T (0, 0, -force) at `body`'s origin, Nm."""
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, data.xpos[body], body)
    return -force * jacp[2]


def lowest_sphere(model, robot: dict, home: np.ndarray) -> tuple[float, list]:
    """World z of the lowest point of the end body's contact spheres at home,
    and the end body's x, y there."""
    data = mujoco.MjData(model)
    data.qpos[:] = home
    mujoco.mj_forward(model, data)
    end = end_body(model, robot)
    low = float("inf")
    for s in robot["plant"]["contact_sphere"]:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, s["link"])
        # The end frame's body in Pliant's model is every MuJoCo body
        # welded to it (fixed joints keep their own bodies here).
        if model.body_weldid[b] != model.body_weldid[end]:
            continue
        c = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.array(s["center"])
        low = min(low, c[2] - s["radius"])
    if low == float("inf"):
        raise SystemExit("no contact sphere on the end frame's body")
    return low, [float(data.xpos[end][0]), float(data.xpos[end][1])]


def static_press(package: pathlib.Path, force: float, q0: np.ndarray) -> dict:
    robot = tomllib.loads((package / "robot.toml").read_text())
    bare = urdf_model(package, robot)
    data = mujoco.MjData(bare)
    data.qpos[:] = q0
    mujoco.mj_forward(bare, data)
    end = end_body(bare, robot)
    name = mujoco.mj_id2name(bare, mujoco.mjtObj.mjOBJ_BODY, end)
    r = 0.03
    plane_z = float(data.xpos[end][2]) - r - 1.0e-3
    model, _ = build(package, table=True, spheres=[(name, [0.0, 0.0, 0.0], r)], plane_z=plane_z)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    for _ in range(3000):
        mujoco.mj_forward(model, data)
        data.qfrc_applied[:] = (
            data.qfrc_bias + press_torque(model, data, end, force) - 2.0 * data.qvel
        )
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    normal = 0.0
    f6 = np.zeros(6)
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, f6)
        normal += f6[0]
    return {
        "mujoco": mujoco.__version__,
        "normal_force": normal,
        "contacts": int(data.ncon),
        "max_speed": float(np.max(np.abs(data.qvel))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True, help="robot package folder (robot.toml + URDF)")
    ap.add_argument("--steps", type=int, default=100_000, help="steps per repeat")
    ap.add_argument("--repeats", type=int, default=5, help="repeats; the best is reported")
    ap.add_argument(
        "--table", action="store_true", help="contact spheres and a table under the end body"
    )
    ap.add_argument("--press", type=float, default=0.0, help="with --table: press down, N")
    ap.add_argument(
        "--static-press", type=float, default=None, help="measure the resting force of a press, N"
    )
    ap.add_argument("--q0", default=None, help="with --static-press: the pose, rad, comma-separated")
    a = ap.parse_args()
    if a.steps < 1 or a.repeats < 1:
        raise SystemExit(f"--steps {a.steps} / --repeats {a.repeats}: accepted >= 1")
    package = pathlib.Path(a.robot)
    if a.static_press is not None:
        robot = tomllib.loads((package / "robot.toml").read_text())
        q0 = (
            np.array([float(x) for x in a.q0.split(",")])
            if a.q0
            else np.array(robot["robot"]["home"], dtype=float)
        )
        print(json.dumps(static_press(package, a.static_press, q0)))
        return
    plane_z, xy = 0.0, None
    if a.table:
        robot = tomllib.loads((package / "robot.toml").read_text())
        bare = urdf_model(package, robot)
        low, xy = lowest_sphere(bare, robot, np.array(robot["robot"]["home"], dtype=float))
        plane_z = low + 0.005
    model, home = build(package, table=a.table, plane_z=plane_z, table_xy=xy)
    data = mujoco.MjData(model)
    best = float("inf")
    # Like the plant benchmark, which restarts from home every 2000 steps
    # so that the arm never runs away (with --table it would otherwise
    # roll over onto the table under the constant press).
    chunk = min(a.steps, 2000)
    contacts = 0
    for _ in range(a.repeats):
        elapsed = 0
        done = 0
        while done < a.steps:
            n = min(chunk, a.steps - done)
            mujoco.mj_resetData(model, data)
            data.qpos[:] = home
            mujoco.mj_forward(model, data)
            # Gravity torque at rest: qfrc_bias with zero velocity (and the
            # press, with --table).
            data.qfrc_applied[:] = data.qfrc_bias
            if a.table and a.press:
                robot = tomllib.loads((package / "robot.toml").read_text())
                data.qfrc_applied[:] += press_torque(model, data, end_body(model, robot), a.press)
            t0 = time.perf_counter_ns()
            # nstep: the loop runs inside MuJoCo, so no Python call per step.
            mujoco.mj_step(model, data, nstep=n)
            elapsed += time.perf_counter_ns() - t0
            done += n
            contacts = max(contacts, int(data.ncon))
        best = min(best, elapsed / a.steps / 1000.0)
    drift = float(np.max(np.abs(data.qpos - home)))
    print(
        json.dumps(
            {
                "mujoco": mujoco.__version__,
                "us_per_step": best,
                "steps": a.steps,
                "repeats": a.repeats,
                "max_drift_rad": drift,
                "contacts": contacts,
            }
        )
    )


if __name__ == "__main__":
    main()
