"""ctypes mirrors of Pliant's wire samples (the Rust crate ``wire``).

Each class is built from ``wire``'s layout table, where every sample is
declared once: :mod:`pliant._layout`, which ``pliant wire python``
generates, holds every field's name, offset, type, array length, unit and
doc. A class gets the field names, order and C types of its
``#[repr(C)]`` Rust struct, its doc with the fields' units, ``unit(field)``
and ``doc(field)``, and ``type_name()`` returns the struct's iceoryx2 type
name with its layout version, so iceoryx2 (which compares type name, size
and alignment) connects a Python port to a Rust one only when they agree.
Building a class checks its ctypes offsets against the table; the test
suite compares every class with ``pliant wire layout --json`` (name, size,
alignment and every field's offset, size and kind) and the table with
``pliant wire python``, so a mirror cannot drift from the Rust types
unnoticed; :func:`check_layout` is the first comparison.

Units are SI (rad, rad/s, Nm, A, m, N; times in ns of CLOCK_MONOTONIC as
u64). Joint arrays hold :data:`MAX_JOINTS` entries; ``n_joints`` says how
many are active.
"""

from __future__ import annotations

import ctypes
from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Tuple, Type

from . import _layout

#: The contract's constants, as ``pliant wire layout --json`` lists them.
CONSTANTS: Dict[str, int] = dict(_layout.CONSTANTS)

#: Largest joint count a sample carries (``wire::MAX_JOINTS``).
MAX_JOINTS = CONSTANTS["MAX_JOINTS"]
#: Bytes of :class:`Wrench` ``link_name`` (``wire::LINK_NAME_CAPACITY``).
LINK_NAME_CAPACITY = CONSTANTS["LINK_NAME_CAPACITY"]
#: Bytes of :class:`SetpointReply` ``message``.
SETPOINT_REPLY_MESSAGE_CAPACITY = CONSTANTS["SETPOINT_REPLY_MESSAGE_CAPACITY"]
#: Bytes of :class:`SupervisorRequest` ``args``.
SUPERVISOR_ARGS_CAPACITY = CONSTANTS["SUPERVISOR_ARGS_CAPACITY"]
#: Bytes of the TOML text of :class:`ConfigRequest` and :class:`ConfigReply`.
CONFIG_TEXT_CAPACITY = CONSTANTS["CONFIG_TEXT_CAPACITY"]
#: :class:`ConfigRequest` ops and :class:`ConfigReply` codes.
CONFIG_REQUEST_SHOW = CONSTANTS["CONFIG_REQUEST_SHOW"]
CONFIG_REQUEST_CHANGE = CONSTANTS["CONFIG_REQUEST_CHANGE"]
CONFIG_REPLY_ACCEPTED = CONSTANTS["CONFIG_REPLY_ACCEPTED"]
CONFIG_REPLY_REFUSED = CONSTANTS["CONFIG_REPLY_REFUSED"]
CONFIG_REPLY_APPLIED = CONSTANTS["CONFIG_REPLY_APPLIED"]
CONFIG_REPLY_DEFERRED = CONSTANTS["CONFIG_REPLY_DEFERRED"]

#: Event ids on every paired event service (``wire::service::event_id``).
EVENT_DATA = CONSTANTS["EVENT_DATA"]
EVENT_PUBLISHER_JOINED = CONSTANTS["EVENT_PUBLISHER_JOINED"]
EVENT_PUBLISHER_LEFT = CONSTANTS["EVENT_PUBLISHER_LEFT"]
EVENT_PUBLISHER_DEAD = CONSTANTS["EVENT_PUBLISHER_DEAD"]

#: :class:`SetpointReply` verdicts.
SETPOINT_REPLY_ACCEPTED = CONSTANTS["SETPOINT_REPLY_ACCEPTED"]
SETPOINT_REPLY_REFUSED = CONSTANTS["SETPOINT_REPLY_REFUSED"]

#: ``Setpoint.mode`` / ``Status.mode`` / ``Torques.mode`` codes.
MODE_JOINT = 1
MODE_TASK = 2

#: ``Status.state`` codes (``wire::ControllerState``).
STATE_WAITING_FOR_SENSORS = 1
STATE_RUNNING = 2
STATE_SENSORS_LOST = 3
STATE_FAULT = 4
STATE_NAMES = {1: "waiting", 2: "running", 3: "sensors lost", 4: "fault"}

#: ``Sensors.flags`` bits.
SENSORS_DEVICE_FAULT = 1 << 0
SENSORS_BRAKES_ENGAGED = 1 << 1
SENSORS_SAFE_STATE = 1 << 2
SENSORS_DEVICE_LOST = 1 << 3

#: ``Sensors.backend_kind`` codes.
BACKEND_SIM = 1
BACKEND_REAL = 2


class Field(NamedTuple):
    """One field of a sample, as ``wire``'s layout table declares it."""

    #: Name, as in the Rust struct.
    name: str
    #: Offset from the start of the struct, bytes.
    offset: int
    #: Element type: ``u8``, ``u32``, ``u64`` or ``f64``.
    scalar: str
    #: Entries of an array field, None for a scalar.
    array_len: Optional[int]
    #: SI unit (``ns``, ``rad``, ``rad/s``, ``Nm``, ``A``, ``m``, ``N``),
    #: ``1`` when dimensionless, empty when no quantity (counter, code, text).
    unit: str
    #: What it is, with its frame.
    doc: str


#: ``rust_name -> (type_name, doc, fields)``, in the order of ``wire::layout::all``.
_TABLE: Dict[str, Tuple[str, str, List[Field]]] = {
    rust_name: (type_name, doc, [Field(*f) for f in fields])
    for rust_name, type_name, doc, fields in _layout.SAMPLES
}

_SCALAR_CTYPES = {
    "u8": ctypes.c_uint8,
    "u32": ctypes.c_uint32,
    "u64": ctypes.c_uint64,
    "f64": ctypes.c_double,
}

#: Every class built so far, by name.
_BUILT: Dict[str, Type["_Sample"]] = {}


def _ctype(f: Field) -> Any:
    c = _SCALAR_CTYPES[f.scalar]
    return c if f.array_len is None else c * f.array_len


def _docstring(doc: str, fields: List[Field]) -> str:
    lines = [doc, "", "Fields (unit):", ""]
    for f in fields:
        unit = f" [{f.unit}]" if f.unit else ""
        lines.append(f"- ``{f.name}``{unit}: {f.doc}")
    return "\n".join(lines)


class _SampleType(type(ctypes.Structure)):  # type: ignore[misc]
    """Metaclass of the mirrors: a class named like a sample of the layout
    table gets that sample's type name, ctypes fields and doc from it, and
    its offsets are checked against the table."""

    def __new__(mcs, name: str, bases: Tuple[type, ...], ns: Dict[str, Any]) -> Any:
        if any(b.__dict__.get("_IS_BASE") for b in bases):
            if name not in _TABLE:
                raise TypeError(f"{name}: no sample of this name in wire's layout table (pliant._layout)")
            type_name, doc, fields = _TABLE[name]
            ns["_TYPE_NAME"] = type_name
            ns["_FIELDS"] = {f.name: f for f in fields}
            ns["_fields_"] = [(f.name, _ctype(f)) for f in fields]
            if ns.get("__doc__") is None:
                ns["__doc__"] = _docstring(doc, fields)
        return super().__new__(mcs, name, bases, ns)

    def __init__(cls, name: str, bases: Tuple[type, ...], ns: Dict[str, Any]) -> None:
        super().__init__(name, bases, ns)
        if "_FIELDS" in cls.__dict__:
            for f in cls.__dict__["_FIELDS"].values():
                if getattr(cls, f.name).offset != f.offset:
                    raise TypeError(f"{name}.{f.name}: ctypes puts it at {getattr(cls, f.name).offset}, wire at {f.offset}")
            _BUILT[name] = cls  # type: ignore[assignment]


class _Sample(ctypes.Structure, metaclass=_SampleType):
    """Base of every mirror: the iceoryx2 type name, the fields' units and
    docs, and a readable repr."""

    _IS_BASE = True
    _TYPE_NAME = ""
    _FIELDS: Dict[str, Field] = {}

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, layout version included."""
        return cls._TYPE_NAME

    @classmethod
    def fields(cls) -> List[Field]:
        """Every field as the layout table declares it, in order."""
        return list(cls._FIELDS.values())

    @classmethod
    def unit(cls, field: str) -> str:
        """The SI unit of ``field`` (empty: no quantity; ``1``: dimensionless)."""
        return cls._FIELDS[field].unit

    @classmethod
    def doc(cls, field: str) -> str:
        """What ``field`` is."""
        return cls._FIELDS[field].doc

    def __repr__(self) -> str:
        n = getattr(self, "n_joints", MAX_JOINTS)
        parts = []
        for name, ctype in self._fields_:
            v = getattr(self, name)
            if isinstance(v, ctypes.Array):
                v = list(v)[: n if len(v) == MAX_JOINTS else len(v)]
            parts.append(f"{name}={v!r}")
        return f"{type(self).__name__}({', '.join(parts)})"


# One class per sample: the fields, the type name and the doc come from
# the layout table by the class's name; what a class adds is its methods.


class Readings(_Sample):
    pass


class Currents(_Sample):
    pass


class Sensors(_Sample):
    pass


class Torques(_Sample):
    pass


class Setpoint(_Sample):
    pass


class SetpointReply(_Sample):
    def text(self) -> str:
        """The refusal message (empty when accepted)."""
        n = min(int(self.message_len), SETPOINT_REPLY_MESSAGE_CAPACITY)
        return bytes(self.message[:n]).decode("utf-8", errors="replace")


class Status(_Sample):
    pass


class Wrench(_Sample):
    pass


class Truth(_Sample):
    pass


class HalControl(_Sample):
    pass


class HalOwner(_Sample):
    pass


class SupervisorRequest(_Sample):
    pass


class ConfigRequest(_Sample):
    def set_text(self, text: str) -> None:
        """Writes ``text`` (UTF-8) into the request; ValueError when it
        does not fit."""
        data = text.encode("utf-8")
        if len(data) > CONFIG_TEXT_CAPACITY:
            raise ValueError(
                f"configuration text of {len(data)} bytes: at most {CONFIG_TEXT_CAPACITY} fit a request"
            )
        ctypes.memset(ctypes.addressof(self.text), 0, CONFIG_TEXT_CAPACITY)
        ctypes.memmove(ctypes.addressof(self.text), data, len(data))
        self.text_len = len(data)


class ConfigReply(_Sample):
    def text_str(self) -> str:
        """The reply's text."""
        n = min(int(self.text_len), CONFIG_TEXT_CAPACITY)
        return bytes(self.text[:n]).decode("utf-8", errors="replace")


class GripperState(_Sample):
    def address_str(self) -> str:
        """Where the publishing node reaches the hand (``IP:PORT``)."""
        return bytes(self.hand_address).split(b"\0", 1)[0].decode("utf-8", errors="replace")


class Contact(_Sample):
    def link_str(self) -> str:
        """The link of the touching sphere (empty in a ``count`` 0 sample)."""
        return bytes(self.link_name).split(b"\0", 1)[0].decode("utf-8", errors="replace")

    def obstacle_str(self) -> str:
        """The obstacle's name."""
        return bytes(self.obstacle_name).split(b"\0", 1)[0].decode("utf-8", errors="replace")


def _all_types() -> List[Type[_Sample]]:
    missing = [name for name in _TABLE if name not in _BUILT]
    if missing:
        raise TypeError(f"wire's layout table has samples without a class in pliant.wire: {missing}")
    return [_BUILT[name] for name in _TABLE]


#: Every mirror, in the order of ``wire::layout::all``.
ALL_TYPES: List[Type[_Sample]] = _all_types()

_SCALARS = {
    ctypes.c_uint8: "u8",
    ctypes.c_uint32: "u32",
    ctypes.c_uint64: "u64",
    ctypes.c_double: "f64",
}


def _kind(ctype: Any) -> str:
    """The layout's kind string of a ctypes field type (``f64[16]``)."""
    if issubclass(ctype, ctypes.Array):
        return f"{_kind(ctype._type_)}[{ctype._length_}]"
    for c, name in _SCALARS.items():
        if ctype is c:
            return name
    raise TypeError(f"unsupported field type {ctype!r}")


def layout_of(cls: Type[_Sample]) -> Dict[str, Any]:
    """This mirror's layout in the form of ``pliant wire layout --json``."""
    return {
        "rust_name": cls.__name__,
        "type_name": cls.type_name(),
        "size": ctypes.sizeof(cls),
        "align": ctypes.alignment(cls),
        "fields": [
            {
                "name": name,
                "offset": getattr(cls, name).offset,
                "size": getattr(cls, name).size,
                "kind": _kind(ctype),
            }
            for name, ctype in cls._fields_
        ],
    }


def check_layout(rust: Mapping[str, Any]) -> List[str]:
    """Compares every mirror with the Rust layout (the parsed JSON of
    ``pliant wire layout --json``); returns one line per difference, empty
    when all agree (same types, names, sizes, alignments, field names,
    offsets, sizes, kinds and constants)."""
    problems: List[str] = []
    theirs = {t["rust_name"]: t for t in rust["types"]}
    ours = {cls.__name__: layout_of(cls) for cls in ALL_TYPES}
    for name in sorted(set(theirs) - set(ours)):
        problems.append(f"{name}: in the Rust layout, no Python mirror")
    for name in sorted(set(ours) - set(theirs)):
        problems.append(f"{name}: Python mirror of no Rust type")
    for name in sorted(set(ours) & set(theirs)):
        a, b = ours[name], theirs[name]
        for key in ("type_name", "size", "align"):
            if a[key] != b[key]:
                problems.append(f"{name}.{key}: Python {a[key]!r}, Rust {b[key]!r}")
        if a["fields"] != b["fields"]:
            problems.append(f"{name}.fields: Python {a['fields']!r}, Rust {b['fields']!r}")
    for key, value in rust.get("constants", {}).items():
        if CONSTANTS.get(key) != value:
            problems.append(f"constant {key}: Python {CONSTANTS.get(key)!r}, Rust {value!r}")
    return problems
