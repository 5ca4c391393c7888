"""iceoryx2 plumbing with Pliant's settings (the Rust ``wire::ipc`` and
``wire::service``): the config (file, prefix), a node, and typed
:class:`Sender` / :class:`Receiver` pairs, each with the paired event
service of the same name that wakes the reader.

Ordering rule, as on the Rust side: a writer sends the sample *before* it
notifies, and a reader sleeps only after it found the queue empty, so no
wake-up is lost.
"""

from __future__ import annotations

import ctypes
import os
import time
from dataclasses import dataclass
from typing import Generic, List, Optional, Type, TypeVar

import iceoryx2 as iox2

from . import wire

T = TypeVar("T", bound=wire._Sample)

#: Defaults shared by every service (``wire::service``).
MAX_BUFFER = 256
LATEST_BUFFER = 2
MAX_SUBSCRIBERS = 8
MAX_NODES = 20


class PliantError(Exception):
    """Base of every error this package raises."""


class PortError(PliantError):
    """A port could not be opened (message names the service)."""


class PublisherTaken(PortError):
    """All publisher slots of a one-publisher service are in use (a second
    controller for the same robot, for example)."""


class MalformedSample(PliantError):
    """A received sample breaks the contract (e.g. ``n_joints`` too large)."""


@dataclass(frozen=True)
class ServiceSpec(Generic[T]):
    """One pub/sub service and its event service: name, sample type and
    the settings both sides open it with (``wire::service::ServiceSpec``)."""

    name: str
    sample: Type[T]
    history: int
    max_publishers: int
    publisher_role: str
    max_buffer: int = MAX_BUFFER


def _spec(ns: str, path: str, sample: Type[T], history: int, max_pub: int, role: str) -> ServiceSpec[T]:
    return ServiceSpec(f"pliant/{ns}/{path}", sample, history, max_pub, role)


def readings(ns: str) -> ServiceSpec[wire.Readings]:
    """``pliant/<ns>/plant/readings``: sim-plant → HAL."""
    return _spec(ns, "plant/readings", wire.Readings, 0, 1, "sim-plant")


def truth(ns: str) -> ServiceSpec[wire.Truth]:
    """``pliant/<ns>/plant/truth``: sim-plant → tools."""
    return _spec(ns, "plant/truth", wire.Truth, 0, 1, "sim-plant")


def contacts(ns: str) -> ServiceSpec[wire.Contact]:
    """``pliant/<ns>/plant/contacts``: sim-plant → tools, one sample per
    contact of a step."""
    return _spec(ns, "plant/contacts", wire.Contact, 0, 1, "sim-plant")


def currents(ns: str) -> ServiceSpec[wire.Currents]:
    """``pliant/<ns>/hal/currents``: HAL → sim-plant (one publisher)."""
    return _spec(ns, "hal/currents", wire.Currents, 0, 1, "hal")


def sensors(ns: str) -> ServiceSpec[wire.Sensors]:
    """``pliant/<ns>/hal/sensors``: HAL → controller (two publishers: a hot swap)."""
    return _spec(ns, "hal/sensors", wire.Sensors, 0, 2, "hal")


def torques(ns: str) -> ServiceSpec[wire.Torques]:
    """``pliant/<ns>/controller/torques``: controller → HAL (one publisher)."""
    return _spec(ns, "controller/torques", wire.Torques, 0, 1, "controller")


def status(ns: str) -> ServiceSpec[wire.Status]:
    """``pliant/<ns>/controller/status``: controller → tools."""
    return _spec(ns, "controller/status", wire.Status, 0, 1, "controller")


def setpoint_reply(ns: str) -> ServiceSpec[wire.SetpointReply]:
    """``pliant/<ns>/controller/setpoint_reply``: controller → tools."""
    return _spec(ns, "controller/setpoint_reply", wire.SetpointReply, 0, 1, "controller")


def setpoint(ns: str) -> ServiceSpec[wire.Setpoint]:
    """``pliant/<ns>/tools/setpoint``: tools → controller (history 1)."""
    return _spec(ns, "tools/setpoint", wire.Setpoint, 1, 4, "tools")


def wrench(ns: str) -> ServiceSpec[wire.Wrench]:
    """``pliant/<ns>/tools/wrench``: tools → sim-plant."""
    return _spec(ns, "tools/wrench", wire.Wrench, 0, 4, "tools")


def gripper(ns: str) -> ServiceSpec[wire.GripperState]:
    """``pliant/<ns>/gripper/state``: ``pliant gripper serve`` → tools (history 1)."""
    return _spec(ns, "gripper/state", wire.GripperState, 1, 1, "gripper")


#: Buffer depth of the configuration services (16 KiB samples).
CONFIG_BUFFER = 8


def config_request(ns: str) -> ServiceSpec[wire.ConfigRequest]:
    """``pliant/<ns>/tools/config_request``: tools → controller."""
    return ServiceSpec(
        f"pliant/{ns}/tools/config_request", wire.ConfigRequest, 0, 4, "tools", CONFIG_BUFFER
    )


def config_reply(ns: str) -> ServiceSpec[wire.ConfigReply]:
    """``pliant/<ns>/controller/config_reply``: controller → tools."""
    return ServiceSpec(
        f"pliant/{ns}/controller/config_reply", wire.ConfigReply, 0, 1, "controller", CONFIG_BUFFER
    )


def config(path: Optional[str] = None, prefix: Optional[str] = None) -> "iox2.config.Config":
    """The iceoryx2 config of a Pliant process: the file at ``path`` if
    given, else iceoryx2's built-in defaults (never a file found by
    iceoryx2 in the working or user directory); ``prefix`` (default
    ``$PLIANT_IOX2_PREFIX``, as the Rust tools read it) gives it its own
    file prefix, so only processes with the same prefix see each other."""
    if path is not None:
        cfg = iox2.config.from_file(iox2.FilePath.new(str(path)))
    else:
        cfg = iox2.config.default()
    if prefix is None:
        prefix = os.environ.get("PLIANT_IOX2_PREFIX")
    if prefix:
        cfg.global_cfg.prefix = iox2.FileName.new(prefix)
    return cfg


def _prefix_of(cfg: "iox2.config.Config") -> str:
    return cfg.global_cfg.prefix.to_string()


def _suffix_of(cfg: "iox2.config.Config") -> str:
    return cfg.global_cfg.node.global_mgmt_suffix.to_string()


def _global_segments(cfg: "iox2.config.Config") -> List[str]:
    prefix, suffix = _prefix_of(cfg), _suffix_of(cfg)
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return []
    return [os.path.join("/dev/shm", n) for n in names if n.startswith(prefix) and n.endswith(suffix)]


def restrict_global_segment(cfg: "iox2.config.Config") -> int:
    """Makes this user's global management segment of ``cfg``'s prefix
    owner-only (0600), as ``wire::ipc::restrict_global_segment`` does:
    iceoryx2 0.10 creates that one file 0666. Returns files changed."""
    changed = 0
    for path in _global_segments(cfg):
        try:
            st = os.lstat(path)
            if st.st_uid == os.geteuid() and st.st_mode & 0o077:
                os.chmod(path, 0o600)
                changed += 1
        except OSError:
            pass
    return changed


def open_node(name: str, cfg: "iox2.config.Config") -> "iox2.Node":
    """An iceoryx2 node named ``name`` (Pliant's processes use
    ``<role>@<ns>``). iceoryx2's own signal handlers are not installed
    (Python keeps its own); dead nodes' resources are removed on creation."""
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    restrict_global_segment(cfg)
    return node


def release_prefix(cfg: "iox2.config.Config") -> bool:
    """Gives back what this prefix left when its last user is gone
    (``wire::ipc::release_prefix``): removes dead nodes' resources, then,
    if no node of the prefix is alive, the global management segment.
    Call after every node of the prefix (in any process) has ended.
    Returns whether the segment was removed."""
    alive = 0
    unknown = 0
    for state in iox2.Node.list(iox2.ServiceType.Ipc, cfg):
        if isinstance(state, iox2.NodeState.Alive):
            alive += 1
        elif isinstance(state, iox2.NodeState.Dead):
            try:
                state._0.try_remove_stale_resources()
            except Exception:
                unknown += 1
        else:
            unknown += 1
    if alive or unknown:
        return False
    removed = False
    for path in _global_segments(cfg):
        try:
            os.unlink(path)
            removed = True
        except OSError:
            pass
    return removed


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC now, ns: the clock of every ``stamp_ns`` on the wire."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def _open(node: "iox2.Node", spec: ServiceSpec[T]):
    name = iox2.ServiceName.new(spec.name)
    for attempt in range(50):
        try:
            pubsub = (
                node.service_builder(name)
                .publish_subscribe(spec.sample)
                .history_size(spec.history)
                .subscriber_max_buffer_size(spec.max_buffer)
                .max_publishers(spec.max_publishers)
                .max_subscribers(MAX_SUBSCRIBERS)
                .max_nodes(MAX_NODES)
                .enable_safe_overflow(True)
                .open_or_create()
            )
            break
        except Exception as e:  # iceoryx2 raises its own error classes
            text = f"{type(e).__name__}: {e}"
            if "IncompatibleTypes" in text:
                raise PortError(
                    f"{spec.name}: the running system has another layout of this service "
                    f"(this side {spec.sample.type_name()}, {ctypes.sizeof(spec.sample)} B): "
                    f"a mismatched build; {text}"
                ) from e
            if ("SystemInFlux" in text or "IsMarkedForDestruction" in text) and attempt < 49:
                time.sleep(0.002)
                continue
            raise PortError(f"{spec.name}: cannot open the pub/sub service: {text}") from e
    for attempt in range(50):
        try:
            event = (
                node.service_builder(name)
                .event()
                .event_id_max_value(wire.EVENT_PUBLISHER_DEAD)
                .max_notifiers(spec.max_publishers)
                .max_listeners(MAX_SUBSCRIBERS)
                .max_nodes(MAX_NODES)
                .notifier_created_event(iox2.EventId.new(wire.EVENT_PUBLISHER_JOINED))
                .notifier_dropped_event(iox2.EventId.new(wire.EVENT_PUBLISHER_LEFT))
                .notifier_dead_event(iox2.EventId.new(wire.EVENT_PUBLISHER_DEAD))
                .open_or_create()
            )
            break
        except Exception as e:
            text = f"{type(e).__name__}: {e}"
            if ("SystemInFlux" in text or "IsMarkedForDestruction" in text) and attempt < 49:
                time.sleep(0.002)
                continue
            raise PortError(f"{spec.name}: cannot open the event service: {text}") from e
    return pubsub, event


class Sender(Generic[T]):
    """The writing side of one service: a publisher, and the notifier that
    wakes its readers (Rust readers sleep on it)."""

    def __init__(self, node: "iox2.Node", spec: ServiceSpec[T]) -> None:
        self.spec = spec
        self._pubsub, self._event = _open(node, spec)
        try:
            self._publisher = self._pubsub.publisher_builder().create()
        except Exception as e:
            text = f"{type(e).__name__}: {e}"
            if "ExceedsMaxSupportedPublishers" in text:
                raise PublisherTaken(
                    f"{spec.name}: all {spec.max_publishers} publisher slot(s) are taken "
                    f"(another {spec.publisher_role} runs for this robot); refused"
                ) from e
            raise PortError(f"{spec.name}: cannot create a publisher: {text}") from e
        self._notifier = (
            self._event.notifier_builder().default_event_id(iox2.EventId.new(wire.EVENT_DATA)).create()
        )

    def send(self, sample: T) -> int:
        """Publishes a copy of ``sample``, then wakes the readers; returns
        how many subscribers received it."""
        delivered = self._publisher.send_copy(sample)
        self._notifier.notify()
        return int(delivered or 0)

    def update_connections(self) -> None:
        """Connects subscribers that joined since the last send and delivers
        the service history to them (iceoryx2 pushes it from this side)."""
        self._publisher.update_connections()

    def close(self) -> None:
        """Drops the ports (the readers see the publisher leave)."""
        for attr in ("_notifier", "_publisher"):
            port = getattr(self, attr, None)
            if port is not None:
                port.delete()
                setattr(self, attr, None)
        self._pubsub = self._event = None


class Receiver(Generic[T]):
    """The reading side of one service: a subscriber with a queue of
    ``buffer`` samples, and the listener that sleeps until a writer
    notifies."""

    def __init__(self, node: "iox2.Node", spec: ServiceSpec[T], buffer: int = LATEST_BUFFER) -> None:
        if not 1 <= buffer <= spec.max_buffer:
            raise ValueError(f"{spec.name}: buffer = {buffer}: accepted 1..={spec.max_buffer}")
        self.spec = spec
        self._pubsub, self._event = _open(node, spec)
        self._subscriber = (
            self._pubsub.subscriber_builder()
            .buffer_size(buffer)
            .history_request(min(spec.history, buffer))
            .create()
        )
        self._listener = self._event.listener_builder().create()
        self._size = ctypes.sizeof(spec.sample)

    def take_next(self) -> Optional[T]:
        """The oldest queued sample (a copy), or None."""
        s = self._subscriber.receive()
        if s is None:
            return None
        out = self.spec.sample()
        ctypes.memmove(ctypes.addressof(out), s.payload_ptr, self._size)
        s.delete()
        n = getattr(out, "n_joints", 0)
        if n > wire.MAX_JOINTS:
            raise MalformedSample(
                f"{self.spec.name}: {self.spec.sample.type_name()}: n_joints = {n} exceeds "
                f"MAX_JOINTS = {wire.MAX_JOINTS}"
            )
        return out

    def take_latest(self) -> Optional[T]:
        """The newest queued sample, dropping older queued ones, or None."""
        latest = None
        while True:
            s = self.take_next()
            if s is None:
                return latest
            latest = s

    def drain_events(self) -> int:
        """Takes pending notifications without blocking; returns how many."""
        return sum(a.count for a in self._listener.try_wait())

    def wait_event(self, timeout: float) -> int:
        """Sleeps until a notification arrives or ``timeout`` seconds pass;
        returns the notifications taken (0 on timeout)."""
        got = self.drain_events()
        if got or timeout <= 0:
            return got
        return sum(a.count for a in self._listener.timed_wait(iox2.Duration.from_secs_f64(timeout)))

    def recv_timeout(self, timeout: float) -> Optional[T]:
        """The newest sample, waiting up to ``timeout`` seconds for one;
        None when none arrived."""
        deadline = time.monotonic() + timeout
        while True:
            s = self.take_latest()
            if s is not None:
                return s
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.wait_event(left)

    def recv_next(self, timeout: float) -> Optional[T]:
        """The oldest queued sample, waiting up to ``timeout`` seconds for
        one; None when none arrived."""
        deadline = time.monotonic() + timeout
        while True:
            s = self.take_next()
            if s is not None:
                return s
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.wait_event(left)

    def close(self) -> None:
        """Drops the ports."""
        for attr in ("_listener", "_subscriber"):
            port = getattr(self, attr, None)
            if port is not None:
                port.delete()
                setattr(self, attr, None)
        self._pubsub = self._event = None
