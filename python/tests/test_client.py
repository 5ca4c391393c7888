"""The client against running lockstep systems: read, iterate, set,
refusal, push, one publisher per controller service."""

import gc

import numpy as np
import pytest
from conftest import leftovers, unique

import pliant
from pliant import ipc, wire

HOME = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])


def test_read_iterate_set_refuse_push(start_system):
    s = start_system("client")
    robot = s.robot

    # Read: NumPy arrays of the active joints.
    sensors = robot.sensors()
    status = robot.status()
    truth = robot.truth()
    for a in (sensors.q_s, sensors.qd_s, sensors.tau_s, status.q_n, status.tau_c, truth.q, truth.tau_ext):
        assert isinstance(a, np.ndarray) and a.shape == (7,)
    assert status.state == "running" and status.mode == "joint"
    assert np.abs(truth.q - HOME).max() < 1e-2, truth.q
    assert status.x_n_position.shape == (3,) and abs(np.linalg.norm(status.x_n_orientation) - 1) < 1e-9

    # Iterate: samples in publication order (a reader slower than the
    # loop loses the oldest of its 256-sample queue, never the order).
    seqs = []
    for st in robot.iterate("status", timeout=5.0):
        seqs.append(st.seq)
        if len(seqs) == 200:
            break
    assert all(a < b for a, b in zip(seqs, seqs[1:])), seqs

    # Set: accepted, then the arm goes there.
    goal = truth.q + np.array([0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    robot.set_joint(goal)
    # The reply comes as the controller takes the goal; the status that
    # names it closes that period (a fresh sample may still be the one
    # before: seen once on a fresh-clone run).
    accepted = 0
    for st in robot.iterate("status", timeout=5.0):
        if st.setpoint_seq != 0:
            accepted = st.setpoint_seq
            break
    assert accepted != 0
    for st in robot.iterate("status", timeout=5.0):
        if st.device_time_ns > status.device_time_ns + 3_000_000_000:
            break
    assert abs(robot.truth().q[3] - goal[3]) < 0.05, robot.truth().q

    # Refusal: the controller's message, and the goal stays (a velocity to
    # arrive with beyond the trajectory's limit).
    with pytest.raises(pliant.Refused, match="trajectory.max_joint_velocity"):
        robot.set_joint(goal, qd=[0.0, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0])
    assert robot.status().setpoint_seq == accepted
    assert robot.status().setpoints_rejected == 1
    # Refused before sending, by the package's limits (as `pliant set`).
    with pytest.raises(pliant.Refused, match=r"q\[1\] \(joint_2\) = 5.0 rad is outside its limits"):
        robot.set_joint([0.0, 5.0, 3.14, -2.27, 0.0, 0.96, 1.57])
    with pytest.raises(pliant.Refused, match="has norm"):
        robot.set_pose([0.4, 0.0, 0.4], [1.0, 0.1, 0.0, 0.0])
    assert robot.status().setpoints_rejected == 1

    # A pose goal through the same service.
    here = robot.status()
    robot.set_pose(here.x_n_position + [0.0, 0.0, -0.02], here.x_n_orientation)
    assert robot.status().mode == "task"

    # Push: the plant shows the external torque.
    robot.push("end_effector_link", [10.0, 0.0, 0.0], duration=0.2)
    with pytest.raises(pliant.Refused, match="not a link"):
        robot.push("no_such_link", [10.0, 0.0, 0.0], duration=0.2)


def test_gains_and_law_change_live(start_system):
    s = start_system("live")
    robot = s.robot
    robot.set_joint(robot.status().q_n)
    # Wait for the controller's window of normal steps (500 periods).
    t0 = robot.status().device_time_ns
    for st in robot.iterate("status", timeout=5.0):
        if st.device_time_ns > t0 + 700_000_000:
            break
    h = robot.set_gains(kp=30.0, **{"gains.kd": 3})
    assert h.applied and h.blend_periods >= 1
    assert 0 < h.tau_step_max <= h.tau_step_normal, h
    assert "kp = 30.0" in h.config and "kp = 30.0" in robot.live_config()
    h = robot.set_law("joint-impedance")
    assert h.applied and h.tau_step_max <= h.tau_step_normal, h
    assert 'law = "joint-impedance"' in robot.live_config()
    # Refused with the controller's message; nothing changes.
    with pytest.raises(pliant.Refused, match=r"controller\.gains\.kp = -1.*accepted"):
        robot.set_gains(kp=-1.0)
    with pytest.raises(pliant.Refused, match="refuses the current goal"):
        robot.set_law("cartesian-impedance")
    with pytest.raises(pliant.Refused, match="controller.dt"):
        robot.set_gains(dt=0.002)
    live = robot.live_config()
    assert "kp = 30.0" in live and 'law = "joint-impedance"' in live
    with pytest.raises(ValueError, match="finite"):
        robot.set_gains(kp=float("nan"))


def test_pushed_torque_is_seen_in_truth(start_system):
    s = start_system("push")
    seen = 0.0
    s.robot.push("end_effector_link", [0.0, 20.0, 0.0], duration=0.5)
    for t in s.robot.iterate("truth", timeout=5.0):
        seen = max(seen, float(np.abs(t.tau_ext).max()))
        if seen > 0.5:
            break
    assert seen > 0.5


def test_second_controller_publisher_is_refused(start_system):
    s = start_system("single")
    with pytest.raises(pliant.PublisherTaken, match="controller/torques"):
        ipc.Sender(s.robot.node, ipc.torques(s.ns))
    # The running controller kept control.
    assert s.robot.status().state == "running"


def test_reads_time_out_without_a_system():
    ns, prefix = unique("none")
    robot = pliant.Robot(ns, iceoryx2_prefix=prefix)
    try:
        with pytest.raises(pliant.NoAnswer, match="controller/status"):
            robot.status(timeout=0.2)
        with pytest.raises(pliant.NoAnswer, match="no controller is running"):
            robot.set_joint(HOME, timeout=0.2)
    finally:
        robot.close()
        gc.collect()
        ipc.release_prefix(ipc.config(prefix=prefix))
    assert leftovers(prefix) == []


def test_a_stream_of_goals_is_followed_and_a_refusal_is_raised(start_system):
    """``robot.stream``: a 0.2 rad, 0.5 Hz cosine on joint 4 sent at 30 Hz of
    the system's device time (lockstep runs faster than real time, so the
    goals are paced by the status' clock): every goal taken, joint 4 moves
    through its 0.4 rad, the arm comes to rest at the last goal; a goal
    whose velocity breaks the limit is refused and raised."""
    s = start_system("stream")
    robot = s.robot
    start = robot.status()
    q0 = start.q_n.copy()
    rate = 30.0
    t0 = start.device_time_ns
    sent = 0
    lo, hi = np.inf, -np.inf
    with robot.stream(rate_hz=rate) as stream:
        for st in robot.iterate("status", timeout=10.0):
            t = (st.device_time_ns - t0) * 1e-9
            q4 = robot.truth().q[3]
            lo, hi = min(lo, q4), max(hi, q4)
            if t >= 5.5:
                break
            if t < 4.5 and t * rate >= sent:
                goal = q0.copy()
                goal[3] += 0.2 * (1.0 - np.cos(2.0 * np.pi * 0.5 * sent / rate))
                stream.joint(goal)
                sent += 1
        assert stream.sent == sent >= 130, sent
        # A goal passed faster than the trajectory's limit: refused, and the
        # next call raises it (the controller answers after its period).
        jump = q0.copy()
        jump[3] += 0.3
        stream.joint(jump, qd=[0.0, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0])
        for st in robot.iterate("status", timeout=10.0):
            if st.setpoints_rejected >= 1:
                break
        with pytest.raises(pliant.Refused, match="trajectory.max_joint_velocity"):
            stream.joint(jump, qd=np.zeros(7))
    assert stream.refused >= 1
    assert hi - lo > 0.9 * 0.4, (lo, hi)
    assert robot.status().setpoints_rejected == stream.refused
