"""The Python law (examples/python_law/pd_gravity.py) as the controller
process of a lockstep system: its g(q) is Pliant's, it holds the arm under
gravity with a command every period, answers setpoints, and is refused
as a second controller."""

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import PYTHON_LAW, REPO, child_env, pliant_bin

import pliant

HOME = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])
#: Readings flags (wire::Readings): brakes engaged, command timeout, uncommanded.
NOT_DRIVEN = (1 << 1) | (1 << 2) | (1 << 3)


def law_module():
    spec = importlib.util.spec_from_file_location("pd_gravity", PYTHON_LAW)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("robot", ["gen3", "panda"])
def test_gravity_is_pliants_model(robot):
    law = law_module()
    package = pliant.RobotPackage.resolve(robot, search=[REPO / "robots"])
    g = law.Gravity(package)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = np.array(package.home) + rng.uniform(-0.3, 0.3, len(package.joints))
        out = subprocess.run(
            [str(pliant_bin()), "model", "eval", "--robot", robot, "--q", ",".join(map(repr, q.tolist()))],
            check=True, capture_output=True, text=True,
        )
        rust = np.array(json.loads(out.stdout)["gravity"])
        assert np.abs(g.g(q) - rust).max() < 1e-9 * max(1.0, np.abs(rust).max()), (q, g.g(q), rust)


def test_python_law_holds_the_arm_under_gravity(start_system):
    s = start_system("law", controller_cmd=PYTHON_LAW)
    robot = s.robot
    assert "law python-pd-gravity" in s.output()
    first = robot.truth()
    # Two seconds of simulated time: every period driven (no brakes, no
    # period without a command), the HAL answered on every sensor sample.
    worst = 0.0
    for t in robot.iterate("truth", timeout=5.0):
        assert t.flags & NOT_DRIVEN == 0, f"period at {t.device_time_ns} ns not driven: flags {t.flags:#x}"
        worst = max(worst, float(np.abs(t.q - HOME).max()))
        if t.device_time_ns > first.device_time_ns + 2_000_000_000:
            break
    assert worst < 1e-3, worst
    sensors = robot.sensors()
    assert sensors.raw.deadline_misses == 0
    assert sensors.raw.last_command_sensor_seq >= sensors.seq - 1
    status = robot.status()
    assert status.state == "running" and status.commands > 2000

    # Goals: a joint step is taken and followed (the plant's stiction
    # leaves a static error of up to breakaway / K_p: a PD law has no
    # friction observer; 0.105 rad on this wrist joint), a task goal is refused by this law.
    robot.set_joint(HOME + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0]))
    # Three seconds of device time from the goal: counted from the plant's
    # latest sample, not from the samples read so far (a lockstep system
    # paced by the law runs ahead of this loop's reading).
    taken = robot.truth().device_time_ns
    for t in robot.iterate("truth", timeout=5.0):
        if t.device_time_ns > taken + 3_000_000_000:
            break
    moved = robot.truth().q[5] - HOME[5]
    assert 0.15 < moved < 0.35, robot.truth().q
    with pytest.raises(pliant.Refused, match="joint goals only"):
        robot.set_pose([0.4, 0.0, 0.4])
    with pytest.raises(pliant.Refused, match=r"accepted: \|step\| <= 0.5 rad"):
        robot.set_joint(HOME + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.9]))

    # A second controller (another Python law) is refused; the first keeps control.
    second = subprocess.run(
        [sys.executable, str(PYTHON_LAW), "--ns", s.ns, "--iceoryx2-prefix", s.prefix, "--timing", "lockstep"],
        capture_output=True, text=True, timeout=60, env=child_env(),
    )
    assert second.returncode == 1, second.stderr
    assert "publisher slot" in second.stderr and "controller/torques" in second.stderr, second.stderr
    assert robot.status().state == "running"
