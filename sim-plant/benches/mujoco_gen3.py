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
"""

import argparse
import json
import pathlib
import time
import tomllib

import mujoco
import numpy as np


def build(package: pathlib.Path) -> tuple[mujoco.MjModel, np.ndarray]:
    robot = tomllib.loads((package / "robot.toml").read_text())
    urdf_name = robot["robot"]["urdf"]
    urdf = (package / urdf_name).read_text()
    # MuJoCo reads compiler options from a <mujoco> element inside <robot>.
    urdf = urdf.replace(
        "</robot>",
        '<mujoco><compiler angle="radian" discardvisual="true" '
        'fusestatic="false" balanceinertia="false"/></mujoco></robot>',
    )
    model = mujoco.MjModel.from_xml_string(urdf)
    model.opt.timestep = 0.001
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True, help="robot package folder (robot.toml + URDF)")
    ap.add_argument("--steps", type=int, default=100_000, help="steps per repeat")
    ap.add_argument("--repeats", type=int, default=5, help="repeats; the best is reported")
    a = ap.parse_args()
    if a.steps < 1 or a.repeats < 1:
        raise SystemExit(f"--steps {a.steps} / --repeats {a.repeats}: accepted >= 1")
    model, home = build(pathlib.Path(a.robot))
    data = mujoco.MjData(model)
    best = float("inf")
    for _ in range(a.repeats):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = home
        mujoco.mj_forward(model, data)
        # Gravity torque at rest: qfrc_bias with zero velocity.
        data.qfrc_applied[:] = data.qfrc_bias
        t0 = time.perf_counter_ns()
        # nstep: the loop runs inside MuJoCo, so no Python call per step.
        mujoco.mj_step(model, data, nstep=a.steps)
        best = min(best, (time.perf_counter_ns() - t0) / a.steps / 1000.0)
    drift = float(np.max(np.abs(data.qpos - home)))
    print(
        json.dumps(
            {
                "mujoco": mujoco.__version__,
                "us_per_step": best,
                "steps": a.steps,
                "repeats": a.repeats,
                "max_drift_rad": drift,
            }
        )
    )


if __name__ == "__main__":
    main()
