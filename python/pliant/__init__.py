"""Pliant from Python: read a running Pliant system's sensors, status and
truth as NumPy arrays, send it joint and pose goals and pushes, or run a
control law as its controller process, over the same iceoryx2 services
the Rust processes use.

Modules: :mod:`pliant.wire` (ctypes mirrors of every sample, built from
``wire``'s layout table in :mod:`pliant._layout` and checked against
``pliant wire layout --json``), :mod:`pliant.ipc` (services,
config, typed ports that wake on the paired event service),
:mod:`pliant.client` (:class:`Robot`), :mod:`pliant.package` (robot
packages).
"""

from . import ipc, package, wire
from .client import Handover, NoAnswer, Refused, Robot, SensorsState, StatusState, Stream, TruthState, connect
from .ipc import MalformedSample, PliantError, PortError, PublisherTaken
from .package import PackageError, RobotPackage

__version__ = "0.1.0"

__all__ = [
    "Handover",
    "MalformedSample",
    "NoAnswer",
    "PackageError",
    "PliantError",
    "PortError",
    "PublisherTaken",
    "Refused",
    "Robot",
    "RobotPackage",
    "SensorsState",
    "StatusState",
    "Stream",
    "TruthState",
    "connect",
    "ipc",
    "package",
    "wire",
]
