"""A connection to a running Pliant system: read its sensors, status and
truth as NumPy arrays of the active joints, send joint and pose goals and
pushes through the services and checks ``pliant set`` and ``pliant push``
use.

>>> import pliant
>>> with pliant.connect("gen3") as robot:           # doctest: +SKIP
...     q = robot.status().q_n
...     robot.set_joint(q + 0.1)
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Iterator, Optional, Sequence, Type, TypeVar, Union

import numpy as np

from . import ipc, wire
from .ipc import PliantError
from .package import RobotPackage

T = TypeVar("T", bound=wire._Sample)

#: Accepted deviation of a pose goal's quaternion norm from 1 (``wire::setpoint``).
UNIT_QUATERNION_TOLERANCE = 1e-6


class Refused(PliantError):
    """The controller (or the local check, the same as ``pliant set``'s)
    refused a goal; the robot keeps its previous goal. ``str()`` is the
    refusal: the bound broken, with the field, the value and the accepted
    range."""


class NoAnswer(PliantError, TimeoutError):
    """Nothing answered within the timeout (no controller, no plant)."""


def _joints(a: "wire.ctypes.Array", n: int) -> np.ndarray:
    return np.array(a[:n], dtype=np.float64)


def _vec(a: "wire.ctypes.Array") -> np.ndarray:
    return np.array(a[:], dtype=np.float64)


@dataclass(frozen=True)
class SensorsState:
    """One sensor sample of the HAL (``pliant/Sensors/v2``)."""

    #: HAL's counter.
    seq: int
    #: CLOCK_MONOTONIC at publication, ns.
    stamp_ns: int
    #: Device time, ns (deterministic in lockstep).
    device_time_ns: int
    #: The HAL instance that published it.
    hal_instance_id: int
    #: Link-side position q_s, rad.
    q_s: np.ndarray
    #: Velocity qd_s, rad/s.
    qd_s: np.ndarray
    #: Joint torque sensor tau_s, Nm.
    tau_s: np.ndarray
    #: ``wire.SENSORS_*`` bits.
    flags: int
    #: The sample as received.
    raw: wire.Sensors

    @staticmethod
    def of(s: wire.Sensors) -> "SensorsState":
        n = s.n_joints
        return SensorsState(
            s.seq, s.stamp_ns, s.device_time_ns, s.hal_instance_id,
            _joints(s.q_s, n), _joints(s.qd_s, n), _joints(s.tau_s, n), s.flags, s,
        )


@dataclass(frozen=True)
class StatusState:
    """One status sample of the controller (``pliant/Status/v1``)."""

    seq: int
    stamp_ns: int
    #: Device time of the sensor sample answered, ns.
    device_time_ns: int
    #: ``"waiting"``, ``"running"``, ``"sensors lost"`` or ``"fault"``.
    state: str
    #: ``"joint"`` or ``"task"``.
    mode: str
    #: Commands published since start.
    commands: int
    #: ``seq`` of the last accepted setpoint (0: holding).
    setpoint_seq: int
    #: Setpoints refused since start.
    setpoints_rejected: int
    #: Time of the control law this period, ns.
    compute_ns: int
    #: Nominal position q_n, rad.
    q_n: np.ndarray
    #: Nominal velocity qd_n, rad/s.
    qd_n: np.ndarray
    #: Friction-observer torque f, Nm.
    f: np.ndarray
    #: Task torque tau_task, Nm.
    tau_task: np.ndarray
    #: Commanded torque tau_c, Nm.
    tau_c: np.ndarray
    #: End-frame position at q_n, m, base frame.
    x_n_position: np.ndarray
    #: End-frame orientation at q_n, unit quaternion (w, x, y, z).
    x_n_orientation: np.ndarray
    raw: wire.Status

    @staticmethod
    def of(s: wire.Status) -> "StatusState":
        n = s.n_joints
        return StatusState(
            s.seq, s.stamp_ns, s.device_time_ns,
            wire.STATE_NAMES.get(s.state, f"unknown ({s.state})"),
            {wire.MODE_JOINT: "joint", wire.MODE_TASK: "task"}.get(s.mode, f"unknown ({s.mode})"),
            s.commands, s.setpoint_seq, s.setpoints_rejected, s.compute_ns,
            _joints(s.q_n, n), _joints(s.qd_n, n), _joints(s.f, n), _joints(s.tau_task, n),
            _joints(s.tau_c, n), _vec(s.x_n_position), _vec(s.x_n_orientation), s,
        )


@dataclass(frozen=True)
class TruthState:
    """One true plant state (``pliant/Truth/v1``; simulation only)."""

    seq: int
    stamp_ns: int
    device_time_ns: int
    #: Link position q, rad.
    q: np.ndarray
    #: Link velocity qd, rad/s.
    qd: np.ndarray
    #: Motor position theta, rad.
    theta: np.ndarray
    #: Motor velocity thetad, rad/s.
    thetad: np.ndarray
    #: Joint (spring) torque tau_j, Nm.
    tau_j: np.ndarray
    #: Friction torque tau_f, Nm.
    tau_f: np.ndarray
    #: External torque tau_ext (pushes), Nm.
    tau_ext: np.ndarray
    flags: int
    raw: wire.Truth

    @staticmethod
    def of(s: wire.Truth) -> "TruthState":
        n = s.n_joints
        j = lambda a: _joints(a, n)  # noqa: E731
        return TruthState(
            s.seq, s.stamp_ns, s.device_time_ns, j(s.q), j(s.qd), j(s.theta), j(s.thetad),
            j(s.tau_j), j(s.tau_f), j(s.tau_ext), s.flags, s,
        )


_STREAMS = {
    "sensors": (ipc.sensors, SensorsState.of),
    "status": (ipc.status, StatusState.of),
    "truth": (ipc.truth, TruthState.of),
}


def _finite(name: str, values: Sequence[float]) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise Refused(f"{name}[{i}] = {v} is not finite; accepted: finite values")


class Robot:
    """A tool's connection to one robot namespace (``pliant/<ns>/...``).

    ``ns``: the namespace (default: the package's name, else ``gen3``);
    ``iceoryx2_prefix`` / ``iceoryx2_config``: as ``--iceoryx2-prefix`` /
    ``--iceoryx2-config`` of the Rust tools (the prefix defaults to
    ``$PLIANT_IOX2_PREFIX``); ``package``: a :class:`RobotPackage` (or a
    folder / built-in name for :meth:`RobotPackage.resolve`) whose joint
    limits and links check goals and pushes before they are sent, as
    ``pliant set`` and ``pliant push`` do (without it the controller's and
    the plant's own checks still apply). Use it as a context manager, or
    call :meth:`close`.
    """

    def __init__(
        self,
        ns: Optional[str] = None,
        *,
        iceoryx2_prefix: Optional[str] = None,
        iceoryx2_config: Optional[Union[str, os.PathLike]] = None,
        package: Optional[Union[RobotPackage, str, os.PathLike]] = None,
        node_name: str = "pliant-py",
    ) -> None:
        if package is not None and not isinstance(package, RobotPackage):
            package = RobotPackage.resolve(package)
        self.package: Optional[RobotPackage] = package
        self.ns: str = ns or (package.name if package else "gen3")
        self.config = ipc.config(
            None if iceoryx2_config is None else str(iceoryx2_config), iceoryx2_prefix
        )
        self.node = ipc.open_node(node_name, self.config)
        self._latest: dict = {}

    def __enter__(self) -> "Robot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Drops every port and the node."""
        for rx in self._latest.values():
            rx.close()
        self._latest.clear()
        # The node goes with its last reference (iceoryx2 has no explicit close).
        self.node = None

    # Reading.

    def _latest_of(self, what: str):
        if what not in self._latest:
            spec, _ = _STREAMS[what]
            self._latest[what] = ipc.Receiver(self.node, spec(self.ns), ipc.LATEST_BUFFER)
        return self._latest[what]

    def _read(self, what: str, timeout: float):
        rx = self._latest_of(what)
        s = rx.recv_timeout(timeout)
        if s is None:
            raise NoAnswer(f"no {rx.spec.name} sample within {timeout} s (is the system running?)")
        return _STREAMS[what][1](s)

    def sensors(self, timeout: float = 1.0) -> SensorsState:
        """The newest sensor sample (waits up to ``timeout`` s for one when
        none is queued; :class:`NoAnswer` after that)."""
        return self._read("sensors", timeout)

    def status(self, timeout: float = 1.0) -> StatusState:
        """The newest controller status (as :meth:`sensors`)."""
        return self._read("status", timeout)

    def truth(self, timeout: float = 1.0) -> TruthState:
        """The newest true plant state (as :meth:`sensors`)."""
        return self._read("truth", timeout)

    def iterate(self, what: str, timeout: float = 1.0, buffer: int = ipc.MAX_BUFFER) -> Iterator:
        """Every sample of ``what`` (``"sensors"``, ``"status"`` or
        ``"truth"``) from now on, in order, sleeping on the paired event
        service between them; raises :class:`NoAnswer` when none arrives
        within ``timeout`` s. The queue holds ``buffer`` samples: a slower
        reader loses the oldest."""
        if what not in _STREAMS:
            raise ValueError(f"iterate({what!r}): accepted {sorted(_STREAMS)}")
        spec, convert = _STREAMS[what]
        rx = ipc.Receiver(self.node, spec(self.ns), buffer)
        try:
            while True:
                s = rx.recv_next(timeout)
                if s is None:
                    raise NoAnswer(f"no {rx.spec.name} sample within {timeout} s")
                yield convert(s)
        finally:
            rx.close()

    # Commanding.

    def _send_setpoint(self, sp: wire.Setpoint, timeout: float) -> None:
        """Publishes ``sp`` and keeps the publisher until the controller's
        reply naming its seq (as ``pliant set``): returns when accepted,
        raises :class:`Refused` with the controller's message."""
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout = {timeout} s: accepted > 0")
        status = ipc.Receiver(self.node, ipc.status(self.ns), ipc.LATEST_BUFFER)
        replies = ipc.Receiver(self.node, ipc.setpoint_reply(self.ns), ipc.MAX_BUFFER)
        tx = ipc.Sender(self.node, ipc.setpoint(self.ns))
        try:
            if status.recv_timeout(timeout) is None:
                raise NoAnswer(
                    f"no controller is running for robot '{self.ns}' (no status within {timeout} s)"
                )
            sp.seq = ipc.monotonic_ns()
            sp.stamp_ns = sp.seq
            tx.send(sp)
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                tx.update_connections()
                while (r := replies.take_next()) is not None:
                    if r.setpoint_seq == sp.seq:
                        if r.verdict == wire.SETPOINT_REPLY_ACCEPTED:
                            return
                        raise Refused(r.text())
                replies.wait_event(0.02)
            raise NoAnswer(
                f"the controller of robot '{self.ns}' did not answer the setpoint within {timeout} s"
            )
        finally:
            tx.close()
            replies.close()
            status.close()

    def _joint_setpoint(self, q: Sequence[float], qd: Optional[Sequence[float]]) -> wire.Setpoint:
        q = [float(v) for v in np.asarray(q, dtype=np.float64).ravel()]
        if not 1 <= len(q) <= wire.MAX_JOINTS:
            raise Refused(f"q has {len(q)} values; accepted: 1..={wire.MAX_JOINTS}")
        _finite("q", q)
        if self.package is not None and (why := self.package.check_joint_goal(q)) is not None:
            raise Refused(why)
        sp = wire.Setpoint()
        sp.mode = wire.MODE_JOINT
        sp.n_joints = len(q)
        for i, v in enumerate(q):
            sp.q_d[i] = v
        if qd is not None:
            qd = [float(v) for v in np.asarray(qd, dtype=np.float64).ravel()]
            if len(qd) != len(q):
                raise Refused(f"qd has {len(qd)} values; accepted: {len(q)} (as q)")
            _finite("qd", qd)
            for i, v in enumerate(qd):
                sp.qd_d[i] = v
        return sp

    def _pose_setpoint(
        self,
        position: Sequence[float],
        orientation_wxyz: Sequence[float],
        linear_velocity: Optional[Sequence[float]] = None,
        angular_velocity: Optional[Sequence[float]] = None,
    ) -> wire.Setpoint:
        p = [float(v) for v in position]
        o = [float(v) for v in orientation_wxyz]
        if len(p) != 3 or len(o) != 4:
            raise Refused(f"position has {len(p)} values, orientation {len(o)}; accepted: 3 and 4 (w, x, y, z)")
        _finite("position", p)
        _finite("orientation", o)
        norm = math.sqrt(sum(v * v for v in o))
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise Refused(
                f"quaternion (w, x, y, z) = ({o[0]}, {o[1]}, {o[2]}, {o[3]}) has norm {norm}; "
                f"accepted: unit length within {UNIT_QUATERNION_TOLERANCE}"
            )
        sp = wire.Setpoint()
        sp.mode = wire.MODE_TASK
        for i, v in enumerate(p):
            sp.x_d_position[i] = v
        for i, v in enumerate(o):
            sp.x_d_orientation[i] = v
        for name, vel, field in (
            ("linear_velocity", linear_velocity, sp.x_d_linear_velocity),
            ("angular_velocity", angular_velocity, sp.x_d_angular_velocity),
        ):
            if vel is None:
                continue
            vel = [float(v) for v in vel]
            if len(vel) != 3:
                raise Refused(f"{name} has {len(vel)} values; accepted: 3 (base axes)")
            _finite(name, vel)
            for i, v in enumerate(vel):
                field[i] = v
        return sp

    def set_joint(self, q: Sequence[float], qd: Optional[Sequence[float]] = None, timeout: float = 3.0) -> None:
        """A joint-space goal q_d (rad), optional qd_d (rad/s, default 0:
        arrive at rest). Returns once the controller accepted it; raises
        :class:`Refused` with the bound broken otherwise (the robot keeps
        its goal). For goals sent again and again (teleoperation, a
        policy), :meth:`stream` is the way: it does not wait for each
        answer and tells the controller the stream's velocity and rate."""
        self._send_setpoint(self._joint_setpoint(q, qd), timeout)

    def set_pose(
        self, position: Sequence[float], orientation_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0), timeout: float = 3.0
    ) -> None:
        """A task-space goal of the end frame: position (m, base frame) and
        unit quaternion (w, x, y, z), reached at rest. Accepted or
        :class:`Refused` as :meth:`set_joint`."""
        self._send_setpoint(self._pose_setpoint(position, orientation_wxyz), timeout)

    def stream(self, rate_hz: float, timeout: float = 3.0) -> "Stream":
        """A stream of goals sent ``rate_hz`` times a second by the caller
        (1 ..= 1000 Hz; call :meth:`Stream.joint` or :meth:`Stream.pose` at
        that rate): each goal is published at once with the velocity the
        stream implies and ``reach_in = 1 / rate_hz``, so the controller's
        trajectory passes through the goals instead of stopping at each.
        Use it as a context manager. Waits up to ``timeout`` s for the
        controller's status first (:class:`NoAnswer`)."""
        return Stream(self, rate_hz, timeout)

    def push(
        self,
        frame: str,
        force: Sequence[float],
        torque: Sequence[float] = (0.0, 0.0, 0.0),
        duration: float = 0.5,
        timeout: float = 5.0,
    ) -> None:
        """An external wrench on the simulated robot (``pliant push``):
        force (N) and torque (Nm) in base axes at ``frame``'s origin, for
        ``duration`` s of simulated time. Returns once the plant's truth
        shows it acting (an external joint torque); :class:`NoAnswer` if it
        does not within ``timeout`` s (no plant, or a frame the plant does
        not know)."""
        f = [float(v) for v in force]
        t = [float(v) for v in torque]
        if len(f) != 3 or len(t) != 3:
            raise Refused(f"force has {len(f)} values, torque {len(t)}; accepted: 3 (x, y, z)")
        _finite("force", f)
        _finite("torque", t)
        name = frame.encode("utf-8")
        if not name or len(name) > wire.LINK_NAME_CAPACITY or b"\0" in name:
            raise Refused(
                f"frame {frame!r}: accepted 1..={wire.LINK_NAME_CAPACITY} bytes of UTF-8 without NUL"
            )
        if self.package is not None and frame not in self.package.links:
            raise Refused(f"frame {frame!r} is not a link of {self.package.urdf}; accepted: {self.package.links}")
        if not (math.isfinite(duration) and 0 < duration <= 3600):
            raise Refused(f"duration = {duration} s: accepted 0 < duration <= 3600")
        w = wire.Wrench()
        w.duration_ns = round(duration * 1e9)
        for i, b in enumerate(name):
            w.link_name[i] = b
        for i in range(3):
            w.force[i] = f[i]
            w.torque[i] = t[i]
        truth = ipc.Receiver(self.node, ipc.truth(self.ns), ipc.LATEST_BUFFER)
        tx = ipc.Sender(self.node, ipc.wrench(self.ns))
        try:
            w.seq = ipc.monotonic_ns()
            w.stamp_ns = w.seq
            zero = all(v == 0.0 for v in f + t)
            # Sent until the plant is connected to this new publisher
            # (iceoryx2 delivers only to connected subscribers), as
            # `pliant push` does.
            for _ in range(50):
                tx.update_connections()
                if tx.send(w) > 0:
                    break
                time.sleep(0.02)
            else:
                raise NoAnswer(f"no simulated plant is listening for wrenches on robot '{self.ns}'")
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                s = truth.recv_timeout(0.02)
                if s is not None and s.stamp_ns > w.stamp_ns and (
                    zero or any(v != 0.0 for v in s.tau_ext[: s.n_joints])
                ):
                    return
            raise NoAnswer(
                f"the simulated plant of robot '{self.ns}' shows no external torque from the push on "
                f"{frame!r} within {timeout} s (is it running, and is {frame!r} one of its links?)"
            )
        finally:
            tx.close()
            truth.close()

    # Live configuration (`pliant set gains`, `pliant set law`,
    # `pliant config show --live`).

    def _config_request(self, op: int, text: str, timeout: float) -> wire.ConfigReply:
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout = {timeout} s: accepted > 0")
        status = ipc.Receiver(self.node, ipc.status(self.ns), ipc.LATEST_BUFFER)
        replies = ipc.Receiver(self.node, ipc.config_reply(self.ns), ipc.CONFIG_BUFFER)
        tx = ipc.Sender(self.node, ipc.config_request(self.ns))
        try:
            if status.recv_timeout(timeout) is None:
                raise NoAnswer(
                    f"no controller is running for robot '{self.ns}' (no status within {timeout} s)"
                )
            req = wire.ConfigRequest()
            req.op = op
            req.set_text(text)
            req.seq = ipc.monotonic_ns()
            req.stamp_ns = req.seq
            req.client_id = (os.getpid() << 32) ^ (req.seq & 0xFFFFFFFF)
            end = time.monotonic() + timeout
            sent = False
            while time.monotonic() < end:
                if not sent:
                    tx.update_connections()
                    # No history on this service: send once the
                    # controller's subscriber is connected.
                    sent = tx.send(req) > 0
                while (r := replies.take_next()) is not None:
                    if r.client_id == req.client_id and r.request_seq == req.seq:
                        return r
                replies.wait_event(0.02)
            raise NoAnswer(
                f"the controller of robot '{self.ns}' did not answer within {timeout} s"
            )
        finally:
            tx.close()
            replies.close()
            status.close()

    def live_config(self, timeout: float = 3.0) -> str:
        """The configuration the controller runs now: its ``[controller]``
        table as TOML (keys at the root), changes included."""
        r = self._config_request(wire.CONFIG_REQUEST_SHOW, "", timeout)
        if r.verdict != wire.CONFIG_REPLY_ACCEPTED:
            raise Refused(r.text_str())
        return r.text_str()

    def set_gains(self, changes: Optional[dict] = None, timeout: float = 10.0, **kwargs) -> "Handover":
        """Changes law parameters while the arm runs, as ``pliant set
        gains``: keys of the ``[controller]`` table, dotted
        (``"gains.kp"``, ``"null_space.stiffness"``; the eight gain
        matrices also alone: ``kp=30``), values in the key's unit (numbers,
        lists, list of rows, bools, strings). The controller validates the
        change as a file is validated and blends the new law in within the
        normal torque step; :class:`Refused` carries its message (key,
        value, accepted range) and nothing changes."""
        items = dict(changes or {})
        items.update(kwargs)
        if not items:
            raise ValueError("set_gains: no key given; accepted e.g. kp=30 or {'null_space.stiffness': 5}")
        lines = []
        for key, value in items.items():
            key = key[len("controller."):] if key.startswith("controller.") else key
            if key in _GAIN_NAMES:
                key = f"gains.{key}"
            lines.append(f"{key} = {_toml_value(key, value)}")
        return self._change("\n".join(lines) + "\n", timeout)

    def set_law(self, name: str, timeout: float = 10.0) -> "Handover":
        """Switches the running controller to the built-in law ``name``
        (``compliant``, ``joint-impedance``, ``cartesian-impedance``), as
        ``pliant set law``."""
        return self._change(f"law = {_toml_value('law', name)}\n", timeout)

    def _change(self, text: str, timeout: float) -> "Handover":
        r = self._config_request(wire.CONFIG_REQUEST_CHANGE, text, timeout)
        if r.verdict != wire.CONFIG_REPLY_ACCEPTED:
            raise Refused(r.text_str())
        return Handover(
            applied=r.applied == wire.CONFIG_REPLY_APPLIED,
            sensor_seq=int(r.sensor_seq),
            tau_step_max=float(r.tau_step_max),
            tau_step_normal=float(r.tau_step_normal),
            tau_gap=float(r.tau_gap),
            blend_periods=int(r.blend_periods),
            window_periods=int(r.window_periods),
            config=r.text_str(),
        )


#: The gain matrices that may be named without ``gains.``.
_GAIN_NAMES = ("kp", "kd", "ks", "kr", "kl", "klp", "ktp", "ktd")


def _toml_value(key: str, v: object) -> str:
    """``v`` as a TOML value; ValueError naming ``key`` for anything else."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"{key} = {f}: accepted a finite number")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, x) for x in v) + "]"
    raise ValueError(f"{key} = {v!r}: accepted a number, a list, a list of rows, a bool or a string")


@dataclass(frozen=True)
class Handover:
    """What the controller did with a change (:meth:`Robot.set_gains`,
    :meth:`Robot.set_law`)."""

    #: Handed over while running (else: it takes effect at the next start).
    applied: bool
    #: The first sensor sample the new law answered.
    sensor_seq: int
    #: Largest period-to-period step of τ_c across the change, Nm.
    tau_step_max: float
    #: Largest period-to-period step of τ_c in the window before, Nm.
    tau_step_normal: float
    #: Largest difference of the two laws' commands at the change, Nm.
    tau_gap: float
    #: Periods the new law was blended in over.
    blend_periods: int
    #: Periods of the window before the change.
    window_periods: int
    #: The configuration the controller runs now (TOML).
    config: str


class Stream:
    """Goals streamed at a fixed rate (:meth:`Robot.stream`).

    Each :meth:`joint` (or :meth:`pose`) publishes one goal and returns
    without waiting; the controller's replies are read as they come and the
    first refusal raises :class:`Refused` from the next call (the robot
    keeps following the goals it took). Unless given, the goal's velocity
    is the stream's own: the difference to the previous goal times the
    rate (zero for the first goal), the feed-forward the controller's
    trajectory arrives with; a goal that jumps (a new start, a reset) should
    say ``qd`` itself (zeros: arrive at rest), or its implied velocity may
    exceed ``trajectory.max_joint_velocity`` and be refused. Stop calling
    and the controller brings the arm to rest at the last goal after
    ``trajectory.stream_timeout``."""

    def __init__(self, robot: Robot, rate_hz: float, timeout: float) -> None:
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate_hz = {rate_hz}: accepted 1 ..= 1000 Hz")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout = {timeout} s: accepted > 0")
        self.robot = robot
        #: The rate the caller sends at, Hz.
        self.rate_hz = float(rate_hz)
        #: Goals published and refused so far.
        self.sent = 0
        self.refused = 0
        self._prev: Optional[np.ndarray] = None
        self._prev_pose: Optional[tuple] = None
        ns = robot.ns
        status = ipc.Receiver(robot.node, ipc.status(ns), ipc.LATEST_BUFFER)
        try:
            if status.recv_timeout(timeout) is None:
                raise NoAnswer(f"no controller is running for robot '{ns}' (no status within {timeout} s)")
        finally:
            status.close()
        self._replies = ipc.Receiver(robot.node, ipc.setpoint_reply(ns), ipc.MAX_BUFFER)
        self._tx = ipc.Sender(robot.node, ipc.setpoint(ns))
        self._first_seq: Optional[int] = None
        self._refusal: Optional[str] = None

    def __enter__(self) -> "Stream":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Drops the ports; the controller brings the arm to rest at the
        last goal once the stream timeout passes."""
        for port in ("_tx", "_replies"):
            p = getattr(self, port, None)
            if p is not None:
                p.close()
                setattr(self, port, None)

    def _publish(self, sp: wire.Setpoint) -> None:
        self._check_replies()
        if self._refusal is not None:
            why, self._refusal = self._refusal, None
            raise Refused(why)
        sp.reach_in = 1.0 / self.rate_hz
        sp.seq = ipc.monotonic_ns()
        sp.stamp_ns = sp.seq
        if self._first_seq is None:
            self._first_seq = sp.seq
        self._tx.update_connections()
        self._tx.send(sp)
        self.sent += 1

    def _check_replies(self) -> None:
        if self._first_seq is None:
            return
        while (r := self._replies.take_next()) is not None:
            if r.setpoint_seq >= self._first_seq and r.verdict != wire.SETPOINT_REPLY_ACCEPTED:
                self.refused += 1
                if self._refusal is None:
                    self._refusal = r.text()

    def joint(self, q: Sequence[float], qd: Optional[Sequence[float]] = None) -> None:
        """The next joint goal q_d (rad); ``qd`` (rad/s) the velocity to pass
        it with, by default the stream's own (see :class:`Stream`)."""
        q_arr = np.asarray(q, dtype=np.float64).ravel()
        if qd is None:
            if self._prev is not None and self._prev.shape == q_arr.shape:
                qd = (q_arr - self._prev) * self.rate_hz
            else:
                qd = np.zeros_like(q_arr)
        sp = self.robot._joint_setpoint(q_arr, qd)
        self._publish(sp)
        self._prev = q_arr.copy()

    def pose(
        self,
        position: Sequence[float],
        orientation_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        linear_velocity: Optional[Sequence[float]] = None,
        angular_velocity: Optional[Sequence[float]] = None,
    ) -> None:
        """The next pose goal of the end frame (m, unit quaternion w, x, y,
        z, base frame); the velocities (m/s, rad/s, base axes) by default
        the stream's own: the position's difference and the rotation from
        the previous goal's orientation to this one, times the rate."""
        p = np.asarray(position, dtype=np.float64).ravel()
        o = np.asarray(orientation_wxyz, dtype=np.float64).ravel()
        if self._prev_pose is not None and p.shape == (3,) and o.shape == (4,):
            p0, o0 = self._prev_pose
            if linear_velocity is None:
                linear_velocity = (p - p0) * self.rate_hz
            if angular_velocity is None:
                angular_velocity = _rotation_vector(_qmul(o, _qconj(o0))) * self.rate_hz
        sp = self.robot._pose_setpoint(p, o, linear_velocity, angular_velocity)
        self._publish(sp)
        self._prev_pose = (p.copy(), o.copy())


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _qconj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _rotation_vector(q: np.ndarray) -> np.ndarray:
    """The rotation vector (axis × angle, rad, angle in [0, π]) of the unit
    quaternion q (w, x, y, z)."""
    w, v = q[0], np.asarray(q[1:])
    if w < 0:
        w, v = -w, -v
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return v * (2.0 / w)
    return v * (2.0 * math.atan2(s, w) / s)


def connect(ns: Optional[str] = None, **kwargs) -> Robot:
    """A :class:`Robot` for namespace ``ns`` (keyword arguments as its)."""
    return Robot(ns, **kwargs)
