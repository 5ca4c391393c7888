"""Franka's own libfranka against ``pliant franka-emulator``, for both
protocol versions labs run: libfranka 0.21.3 (protocol 10, the FR3) from
the ``pylibfranka`` wheel and libfranka 0.9.2 (protocol 5, the Panda) from
the ``panda-python`` wheel (``panda_py.libfranka``). Code we did not write
accepting the emulator is what says its protocol is Franka's.

Each emulator binds its own loopback address (libfranka always connects to
port 1337) and is stopped (SIGINT, then SIGKILL after a timeout) even when
a test fails. The measured torque loops run in a process of their own,
as a lab's libfranka program does (in pytest's they would share the GIL
with whatever an earlier test left running), at SCHED_FIFO where the
process may; libfranka's real-time kernel check is off
(``RealtimeConfig.kIgnore``), this machine has no real-time kernel.
"""

from __future__ import annotations

import gc
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator, List, Optional

import pytest

from conftest import STOP_TIMEOUT, child_env, pliant_bin

pylibfranka = pytest.importorskip("pylibfranka")
panda_libfranka = pytest.importorskip("panda_py.libfranka")
import panda_py  # noqa: E402

#: The Panda package's home pose, rad (robots/panda/robot.toml).
HOME = [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]
#: Periods of the 5 s torque loops at 1 kHz.
CYCLES = 5000
#: Joint pushed by the loops (0-based: joint 4) and its torque pulse, Nm,
#: over cycles PULSE; a damping of DAMPING Nm s/rad on every joint brings
#: the arm to rest again.
PUSHED, PULSE_NM, PULSE, DAMPING = 3, 1.5, range(1000, 1300), 2.0

_addresses = [0]


def next_address() -> str:
    """A loopback address of this run's own: 127.<pid>.<n>."""
    _addresses[0] += 1
    pid = os.getpid()
    return f"127.{(pid >> 8) % 250 + 1}.{pid % 250 + 1}.{_addresses[0] % 250 + 1}"


class Emulator:
    def __init__(self, protocol: int, tmp: Path, extra: Optional[List[str]] = None):
        self.address = next_address()
        self.protocol = protocol
        self.log = tmp / f"franka-emulator-{protocol}.log"
        self.proc = subprocess.Popen(
            [str(pliant_bin()), "franka-emulator", "--address", self.address, "--protocol", str(protocol)]
            + (extra or []),
            stdout=subprocess.DEVNULL,
            stderr=self.log.open("wb"),
            env=child_env(),
            preexec_fn=lambda: pin(0),
        )
        deadline = time.monotonic() + 30.0
        while "franka-emulator: tcp" not in self.output():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                pytest.fail(f"franka-emulator did not start:\n{self.output()}")
            time.sleep(0.05)

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def stop(self) -> str:
        """Stops it; its output, which ends with the plant's truth."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.output()

    def true_q(self) -> List[float]:
        out = self.stop()
        assert self.proc.returncode == 0, out
        m = re.search(r"true q \[([^\]]*)\] rad", out)
        assert m, out
        return [float(x) for x in m.group(1).split(",")]


@pytest.fixture
def emulator(tmp_path) -> Iterator:
    started: List[Emulator] = []

    def start(protocol: int, extra: Optional[List[str]] = None) -> Emulator:
        e = Emulator(protocol, tmp_path, extra)
        started.append(e)
        return e

    yield start
    for e in started:
        e.stop()


def pin(cpu: int) -> None:
    """This process (and the threads it starts) on CPU `cpu` of those it may
    use (-1: the last), where there are two or more: the robot's clock and
    the client's loop on CPUs of their own, as a lab's robot and PC are."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) >= 2:
        os.sched_setaffinity(0, {cpus[cpu]})


def realtime() -> None:
    """What a lab's libfranka loop does where allowed (CI runs as root):
    SCHED_FIFO, memory locked (no page fault in the loop), no garbage
    collection pauses."""
    gc.disable()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
    except (PermissionError, OSError):
        pass
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.mlockall(1 | 2)  # MCL_CURRENT | MCL_FUTURE
    except (OSError, AttributeError):
        pass


def normal() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError):
        pass
    gc.enable()


def pylibfranka_robot(address: str):
    return pylibfranka.Robot(address, pylibfranka.RealtimeConfig.kIgnore)


def law(n: int, dq) -> List[float]:
    """Damping on every joint, plus the pulse on the pushed joint."""
    tau = [-DAMPING * v for v in dq]
    if n in PULSE:
        tau[PUSHED] += PULSE_NM
    return tau


def loop_pylibfranka(robot, cycles: int, late_at: int = -1):
    """libfranka 0.21's active torque control; (q at each cycle, rates)."""
    qs, rates = [], []
    ctl = robot.start_torque_control()
    failure = None
    try:
        for n in range(cycles):
            state, _ = ctl.readOnce()
            qs.append(list(state.q))
            rates.append(state.control_command_success_rate)
            if n == late_at:
                time.sleep(0.05)
            ctl.writeOnce(pylibfranka.Torques(law(n, state.dq)))
        state, _ = ctl.readOnce()
        done = pylibfranka.Torques([0.0] * 7)
        done.motion_finished = True
        ctl.writeOnce(done)
    except RuntimeError as e:
        failure = str(e)
    # The active control ends with its object (a traceback holding it
    # would keep the robot busy).
    del ctl
    if failure is not None:
        raise RuntimeError(failure)
    return qs, rates


def loop_panda_py(robot, cycles: int, late_at: int = -1):
    """libfranka 0.9's Robot::control with a torque callback."""
    qs, rates = [], []

    def callback(state, duration):
        n = len(qs)
        qs.append(list(state.q))
        rates.append(state.control_command_success_rate)
        if n == late_at:
            time.sleep(0.05)
        t = panda_libfranka.Torques(law(n, state.dq))
        return panda_libfranka.motion_finished(t) if n + 1 >= cycles else t

    robot.control(callback)
    return qs, rates


CLIENTS = {
    10: (pylibfranka_robot, loop_pylibfranka),
    5: (lambda a: panda_libfranka.Robot(a), loop_panda_py),
}


def run_loop(protocol: int, address: str, cycles: int) -> dict:
    """One torque loop of `cycles` against `address` (in the calling
    process): libfranka's q and success rate at each cycle."""
    make, loop = CLIENTS[protocol]
    robot = make(address)
    realtime()
    try:
        qs, rates = loop(robot, cycles)
    finally:
        normal()
    del robot
    return {"qs": qs, "rates": rates}


def loop_in_own_process(protocol: int, address: str, cycles: int) -> dict:
    """[`run_loop`] in a Python process of its own."""
    code = f"import json, test_franka as t; print(json.dumps(t.run_loop({protocol}, {address!r}, {cycles})))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=Path(__file__).parent,
        capture_output=True,
        text=True,
        timeout=120,
        env=child_env(),
        preexec_fn=lambda: pin(-1),
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("protocol", [10, 5])
def test_read_once_returns_the_emulators_joint_state(emulator, protocol):
    emu = emulator(protocol)
    make, _ = CLIENTS[protocol]
    robot = make(emu.address)
    state = robot.read_once()
    # Protocol 10 carries f32: 1e-6 rad.
    assert max(abs(a - b) for a, b in zip(state.q, HOME)) < 1e-6, state.q
    assert str(state.robot_mode).endswith("Idle"), state.robot_mode
    # The arm rests on its springs: joint 4 carries gravity.
    assert abs(state.tau_J[3]) > 5.0, state.tau_J
    del robot
    assert emu.true_q() == pytest.approx(HOME, abs=1e-6)


@pytest.mark.parametrize("protocol", [10, 5])
def test_libfrankas_set_load_is_what_the_emulator_takes(emulator, protocol):
    """SetLoad as Franka's own code encodes it (the message the franka
    backend sends too): mass, centre of mass in the flange frame and the
    inertia, each field where the emulator reads it."""
    emu = emulator(protocol)
    make, _ = CLIENTS[protocol]
    robot = make(emu.address)
    robot.set_load(0.75, [0.01, -0.02, 0.15], [0.001, 0.0, 0.0, 0.0, 0.002, 0.0, 0.0, 0.0, 0.003])
    want = (
        "load 0.75 kg, centre of mass [0.01, -0.02, 0.15] m in the flange frame, "
        "inertia [0.001, 0.0, 0.0, 0.0, 0.002, 0.0, 0.0, 0.0, 0.003] kg m^2"
    )
    end = time.monotonic() + 10
    while want not in emu.output() and time.monotonic() < end:
        time.sleep(0.02)
    assert want in emu.output(), emu.output()
    del robot


@pytest.mark.parametrize("protocol", [10, 5])
def test_a_torque_loop_holds_the_arm_against_gravity_and_moves_one_joint(emulator, protocol):
    emu = emulator(protocol)
    r = loop_in_own_process(protocol, emu.address, CYCLES)
    qs, rates = r["qs"], r["rates"]
    assert len(qs) == CYCLES
    # Held: no torque but damping, the robot's own gravity compensation
    # carries the arm (without it joint 2 would fall at once).
    held = max(abs(q[i] - qs[0][i]) for q in qs[: PULSE.start] for i in range(7))
    assert held < 1e-4, held
    # libfranka's own figure, as the robot reports it (the share of the
    # last 100 commands in time), over the loop: at least 0.999 for most of
    # it. The median, not every value: the figure is a timing one (rule 2),
    # and this VM stalls a whole process for a few ms now and then, which
    # costs a window of misses however fast the loop is (the README's
    # figures are the means of measured runs).
    after = sorted(rates[100:])
    mean_rate = sum(after) / len(after)
    median = after[len(after) // 2]
    print(f"protocol {protocol}: success rate mean {mean_rate:.4f}, median {median:.3f}, min {after[0]:.2f}; held within {held:.2e} rad")
    assert median >= 0.999, (median, mean_rate, after[0])
    truth = emu.true_q()
    moved = [t - h for t, h in zip(truth, HOME)]
    # The pulse moved joint 4 (0.2 rad at these figures), the rest barely.
    assert moved[PUSHED] > 0.1, moved
    assert max(abs(m) for i, m in enumerate(moved) if i != PUSHED) < 0.05, moved
    # libfranka's last q is the plant's truth, to what the link settles on
    # its spring once the brakes hold the motor after the motion.
    assert qs[-1] == pytest.approx(truth, abs=1e-3)


@pytest.mark.parametrize("protocol", [10, 5])
def test_a_late_command_trips_the_reflex_libfranka_reports_and_recovery_works(emulator, protocol):
    emu = emulator(protocol)
    make, loop = CLIENTS[protocol]
    robot = make(emu.address)
    with pytest.raises(RuntimeError) as e:
        loop(robot, 2000, late_at=500)
    assert "communication_constraints_violation" in str(e.value), e.value
    assert "reflex" in str(e.value), e.value
    state = robot.read_once()
    assert str(state.robot_mode).endswith("Reflex"), state.robot_mode
    robot.automatic_error_recovery()
    assert str(robot.read_once().robot_mode).endswith("Idle")
    # And the arm runs again.
    qs, _ = loop(robot, 200)
    assert len(qs) == 200


def test_a_client_of_the_other_version_is_refused_naming_both_versions(emulator):
    v5 = emulator(5)
    with pytest.raises(Exception) as e:
        pylibfranka_robot(v5.address)
    text = str(e.value)
    assert "server version: 5" in text and "library version: 10" in text, text
    v10 = emulator(10)
    with pytest.raises(panda_py.IncompatibleVersionError) as e:
        panda_libfranka.Robot(v10.address)
    assert (e.value.server_version, e.value.library_version) == (10, 5)
    assert "refused a client of protocol 10" in v5.stop()
    assert "refused a client of protocol 5" in v10.stop()


@pytest.mark.parametrize("protocol", [10, 5])
def test_libfrankas_gripper_drives_the_emulated_hand(emulator, protocol):
    """libfranka's own Gripper (hand protocol 3 in both versions) against
    the emulated Franka Hand, an object of 3 cm between its fingers."""
    emu = emulator(protocol, ["--object-width", "0.03"])
    gripper = (pylibfranka.Gripper if protocol == 10 else panda_libfranka.Gripper)(emu.address)
    assert gripper.homing()
    s = gripper.read_once()
    assert s.max_width == pytest.approx(0.08) and not s.is_grasped, s
    assert gripper.move(0.05, 0.1)
    # libfranka's call returns once the hand has moved: the next state
    # already shows the width.
    assert gripper.read_once().width == pytest.approx(0.05, abs=1e-6)
    # Closing on the object: held.
    assert gripper.grasp(0.03, 0.05, 20.0)
    s = gripper.read_once()
    assert s.is_grasped and s.width == pytest.approx(0.03, abs=1e-6), s
    # Expecting 1 cm, the fingers stop on the 3 cm object: libfranka's false.
    assert not gripper.grasp(0.01, 0.05, 20.0)
    assert not gripper.read_once().is_grasped
    # A width beyond the hand is refused: libfranka raises.
    with pytest.raises(Exception):
        gripper.move(0.2, 0.1)
    assert gripper.stop()
