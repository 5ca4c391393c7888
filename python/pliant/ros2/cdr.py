"""CDR (XCDR1, little endian) for the few standard ROS 2 messages the
bridge speaks: what rmw_zenoh puts in a sample's payload.

A payload is the 4-byte encapsulation header ``00 01 00 00`` (CDR, little
endian) and the message; every primitive is aligned to its size counted
from the end of that header; a string is its byte length including the
terminating NUL (uint32), the bytes and the NUL; a sequence is its
element count (uint32) and the elements. Checked in the tests against
rosbags' own (de)serializer, not against this module.

Decoding is strict: a payload that is short, has another header, a
string without its NUL or not UTF-8, a count beyond what the payload can
hold, or bytes left over raises :class:`CdrError` naming the field.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import List, Sequence, Tuple

#: The encapsulation header of a little-endian plain CDR payload.
HEADER = b"\x00\x01\x00\x00"

_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_F64 = struct.Struct("<d")


class CdrError(ValueError):
    """A payload that is not the message it should be; the text names the
    field."""


class Writer:
    """Appends primitives with CDR alignment."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(HEADER)

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        if pad:
            self.buf += b"\x00" * pad

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += _U32.pack(v)

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf += _I32.pack(v)

    def f64(self, v: float) -> None:
        self._align(8)
        self.buf += _F64.pack(v)

    def f64s(self, vs: Sequence[float]) -> None:
        """A fixed-size run of float64 (no count)."""
        self._align(8)
        self.buf += struct.pack(f"<{len(vs)}d", *vs)

    def string(self, s: str) -> None:
        b = s.encode("utf-8")
        self.u32(len(b) + 1)
        self.buf += b + b"\x00"

    def strings(self, ss: Sequence[str]) -> None:
        self.u32(len(ss))
        for s in ss:
            self.string(s)

    def f64_sequence(self, vs: Sequence[float]) -> None:
        self.u32(len(vs))
        if vs:
            self.f64s(vs)

    def bytes(self) -> bytes:
        return bytes(self.buf)


class Reader:
    """Takes primitives with CDR alignment; every failure names ``what``."""

    __slots__ = ("b", "pos")

    def __init__(self, payload: bytes) -> None:
        if len(payload) < 4:
            raise CdrError(f"payload of {len(payload)} bytes: accepted at least the 4-byte encapsulation header")
        if bytes(payload[:4]) != HEADER:
            raise CdrError(
                f"encapsulation header {bytes(payload[:4]).hex(' ')}: accepted 00 01 00 00 (CDR, little endian)"
            )
        self.b = memoryview(payload)
        self.pos = 4

    def _take(self, n: int, align: int, what: str) -> memoryview:
        self.pos += (-(self.pos - 4)) % align
        end = self.pos + n
        if end > len(self.b):
            raise CdrError(f"{what}: the payload ends at byte {len(self.b)}, the field needs {end}")
        out = self.b[self.pos : end]
        self.pos = end
        return out

    def u32(self, what: str) -> int:
        return _U32.unpack(self._take(4, 4, what))[0]

    def i32(self, what: str) -> int:
        return _I32.unpack(self._take(4, 4, what))[0]

    def f64(self, what: str) -> float:
        return _F64.unpack(self._take(8, 8, what))[0]

    def string(self, what: str) -> str:
        n = self.u32(what)
        if n == 0:
            raise CdrError(f"{what}: string length 0: accepted >= 1 (the terminating NUL counts)")
        raw = self._take(n, 1, what)
        if raw[-1] != 0:
            raise CdrError(f"{what}: string of {n} bytes without its terminating NUL")
        try:
            return bytes(raw[:-1]).decode("utf-8")
        except UnicodeDecodeError as e:
            raise CdrError(f"{what}: not UTF-8 ({e})") from e

    def count(self, what: str, element: int) -> int:
        n = self.u32(what)
        left = len(self.b) - self.pos
        if n * element > left:
            raise CdrError(f"{what}: {n} elements of {element} bytes, but {left} bytes are left")
        return n

    def strings(self, what: str) -> List[str]:
        n = self.count(what, 5)
        return [self.string(f"{what}[{i}]") for i in range(n)]

    def f64_sequence(self, what: str) -> List[float]:
        n = self.count(what, 8)
        if n == 0:
            return []
        return list(struct.unpack(f"<{n}d", self._take(8 * n, 8, what)))

    def end(self, what: str) -> None:
        # rmw payloads may be padded to 4 bytes; anything beyond is not ours.
        left = len(self.b) - self.pos
        if left >= 4:
            raise CdrError(f"{what}: {left} bytes after the message's end")


@dataclass
class Header:
    """std_msgs/Header: ``stamp`` (s, ns) and ``frame_id``."""

    sec: int = 0
    nanosec: int = 0
    frame_id: str = ""

    @staticmethod
    def of_ns(t_ns: int, frame_id: str = "") -> "Header":
        return Header(int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000), frame_id)

    def write(self, w: Writer) -> None:
        w.i32(self.sec)
        w.u32(self.nanosec)
        w.string(self.frame_id)

    @staticmethod
    def read(r: Reader) -> "Header":
        sec = r.i32("header.stamp.sec")
        nanosec = r.u32("header.stamp.nanosec")
        if nanosec >= 1_000_000_000:
            raise CdrError(f"header.stamp.nanosec = {nanosec}: accepted 0 ..= 999999999")
        return Header(sec, nanosec, r.string("header.frame_id"))


@dataclass
class JointState:
    """sensor_msgs/JointState: names, and position (rad or m), velocity
    (rad/s or m/s), effort (Nm or N), each empty or one per name."""

    header: Header = field(default_factory=Header)
    name: List[str] = field(default_factory=list)
    position: List[float] = field(default_factory=list)
    velocity: List[float] = field(default_factory=list)
    effort: List[float] = field(default_factory=list)

    TYPE = "sensor_msgs/msg/JointState"

    def encode(self) -> bytes:
        w = Writer()
        self.header.write(w)
        w.strings(self.name)
        w.f64_sequence(self.position)
        w.f64_sequence(self.velocity)
        w.f64_sequence(self.effort)
        return w.bytes()

    @staticmethod
    def decode(payload: bytes) -> "JointState":
        r = Reader(payload)
        m = JointState(Header.read(r), r.strings("name"))
        m.position = r.f64_sequence("position")
        m.velocity = r.f64_sequence("velocity")
        m.effort = r.f64_sequence("effort")
        r.end("JointState")
        return m


@dataclass
class PoseStamped:
    """geometry_msgs/PoseStamped: position (m) and orientation (unit
    quaternion, stored x, y, z, w as ROS does) in ``header.frame_id``."""

    header: Header = field(default_factory=Header)
    position: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation_xyzw: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    TYPE = "geometry_msgs/msg/PoseStamped"

    def encode(self) -> bytes:
        w = Writer()
        self.header.write(w)
        w.f64s(list(self.position) + list(self.orientation_xyzw))
        return w.bytes()

    @staticmethod
    def decode(payload: bytes) -> "PoseStamped":
        r = Reader(payload)
        h = Header.read(r)
        p = tuple(r.f64(f"pose.position.{a}") for a in "xyz")
        o = tuple(r.f64(f"pose.orientation.{a}") for a in "xyzw")
        r.end("PoseStamped")
        return PoseStamped(h, p, o)  # type: ignore[arg-type]


@dataclass
class WrenchStamped:
    """geometry_msgs/WrenchStamped: force (N) and torque (Nm) in
    ``header.frame_id``'s axes."""

    header: Header = field(default_factory=Header)
    force: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    TYPE = "geometry_msgs/msg/WrenchStamped"

    def encode(self) -> bytes:
        w = Writer()
        self.header.write(w)
        w.f64s(list(self.force) + list(self.torque))
        return w.bytes()

    @staticmethod
    def decode(payload: bytes) -> "WrenchStamped":
        r = Reader(payload)
        h = Header.read(r)
        f = tuple(r.f64(f"wrench.force.{a}") for a in "xyz")
        t = tuple(r.f64(f"wrench.torque.{a}") for a in "xyz")
        r.end("WrenchStamped")
        return WrenchStamped(h, f, t)  # type: ignore[arg-type]


@dataclass
class String:
    """std_msgs/String."""

    data: str = ""

    TYPE = "std_msgs/msg/String"

    def encode(self) -> bytes:
        w = Writer()
        w.string(self.data)
        return w.bytes()

    @staticmethod
    def decode(payload: bytes) -> "String":
        r = Reader(payload)
        m = String(r.string("data"))
        r.end("String")
        return m


def first_non_finite(values: Sequence[float]) -> int:
    """The index of the first value that is not finite, or -1."""
    for i, v in enumerate(values):
        if not math.isfinite(v):
            return i
    return -1
