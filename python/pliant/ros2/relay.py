"""Pliant's own services between hosts over the bridge's Zenoh session.

iceoryx2 is shared memory on one host. This relays the samples of a
namespace's services, byte for byte, on Zenoh keys
``pliant/<ns>/<service>``: from the robot's host (``pliant ros2
--relay``) the loop's outputs, and back from a remote host (``pliant
remote``) the tools' inputs, so that ``pliant status``, ``record``,
``view``, ``set`` and ``push`` work on the remote host against its own
iceoryx2 as if the system ran there. Each sample carries its type name
(layout version included) as the attachment; a sample of another type
name or size (a mismatched build) is refused with a log line, never
published. Inputs from the network are taken on the robot's host only
with ``--allow-commands``.
"""

from __future__ import annotations

import ctypes
import sys
from typing import Callable, Dict, List, Optional

from .. import ipc

#: Robot's host → remote: what the loop and its nodes publish.
OUT: List[str] = [
    "readings",
    "truth",
    "currents",
    "sensors",
    "torques",
    "status",
    "setpoint_reply",
    "gripper",
    "config_reply",
]
#: Remote → robot's host: what tools publish.
IN: List[str] = ["setpoint", "wrench", "config_request"]
#: Samples queued per service and hop (a slow link drops the oldest).
QUEUE = 256


def key(ns: str, service: str) -> str:
    return f"pliant/{ns}/{service}"


def log(msg: str) -> None:
    print(f"pliant relay: {msg}", file=sys.stderr, flush=True)


def _spec(ns: str, service: str) -> ipc.ServiceSpec:
    return getattr(ipc, service)(ns)


def _check(spec: ipc.ServiceSpec, sample) -> Optional[bytes]:
    """The payload when the sample is of ``spec``'s type; None (logged)
    otherwise."""
    name = spec.sample.type_name()
    got = sample.attachment.to_bytes().decode("utf-8", errors="replace") if sample.attachment is not None else ""
    payload = sample.payload.to_bytes()
    size = ctypes.sizeof(spec.sample)
    if got != name or len(payload) != size:
        log(
            f"refused a sample of {spec.name}: type {got or '(none)'} of {len(payload)} bytes; "
            f"accepted {name} of {size} bytes (a mismatched build on the other host)"
        )
        return None
    return payload


class _Hop:
    """Counters shared by both ends."""

    def __init__(self) -> None:
        self.counters: Dict[str, int] = {"relayed_out": 0, "relayed_in": 0, "refused_type": 0, "refused_not_allowed": 0}


def _forward_local(node, ns: str, services: List[str], session, congestion) -> list:
    """Receivers of the local ``services`` and Zenoh publishers for them."""
    out = []
    for name in services:
        spec = _spec(ns, name)
        rx = ipc.Receiver(node, spec, min(QUEUE, spec.max_buffer))
        pub = session.declare_publisher(key(ns, name), congestion_control=congestion)
        out.append((spec, rx, pub, spec.sample.type_name().encode()))
    return out


def _pump(ports: list, counters: Dict[str, int], counter: str) -> None:
    for spec, rx, pub, tname in ports:
        while (s := rx.take_next()) is not None:
            pub.put(ctypes.string_at(ctypes.addressof(s), ctypes.sizeof(s)), attachment=tname)
            counters[counter] += 1


class RobotSide(_Hop):
    """In the bridge: the loop's outputs out; the tools' inputs in (only
    with ``allow``), through ``senders`` where the bridge has one."""

    def __init__(self, session, node, ns: str, allow: bool, senders: Dict[str, Optional[ipc.Sender]]) -> None:
        import zenoh

        super().__init__()
        self.allow = allow
        self.out = _forward_local(node, ns, OUT, session, zenoh.CongestionControl.DROP)
        self.inputs = []
        self._own: List[ipc.Sender] = []
        for name in IN:
            spec = _spec(ns, name)
            tx = senders.get(name)
            if tx is None and allow:
                tx = ipc.Sender(node, spec)
                self._own.append(tx)
            sub = session.declare_subscriber(key(ns, name), zenoh.handlers.RingChannel(QUEUE))
            self.inputs.append((spec, sub, tx))

    def poll(self) -> None:
        _pump(self.out, self.counters, "relayed_out")
        for spec, sub, tx in self.inputs:
            while (s := sub.try_recv()) is not None:
                payload = _check(spec, s)
                if payload is None:
                    self.counters["refused_type"] += 1
                    continue
                if not self.allow or tx is None:
                    self.counters["refused_not_allowed"] += 1
                    log(f"refused {spec.name} from the network: commands are not enabled (pliant ros2 --allow-commands)")
                    continue
                sample = spec.sample.from_buffer_copy(payload)
                tx.update_connections()
                tx.send(sample)
                self.counters["relayed_in"] += 1
                log(f"took {spec.name} #{sample.seq} from the network")
            if tx is not None:
                tx.update_connections()

    def close(self) -> None:
        for _, rx, pub, _ in self.out:
            rx.close()
            pub.undeclare()
        for _, sub, _ in self.inputs:
            sub.undeclare()
        for tx in self._own:
            tx.close()


class RemoteSide(_Hop):
    """On the remote host (``pliant remote``): the robot's outputs into
    the local iceoryx2, the local tools' inputs out."""

    def __init__(self, session, node, ns: str) -> None:
        import zenoh

        super().__init__()
        self.mirrors = []
        for name in OUT:
            spec = _spec(ns, name)
            tx = ipc.Sender(node, spec)
            sub = session.declare_subscriber(key(ns, name), zenoh.handlers.RingChannel(QUEUE))
            self.mirrors.append((spec, sub, tx))
        # Blocking, not dropping: a setpoint must not vanish on a busy link.
        self.out = _forward_local(node, ns, IN, session, zenoh.CongestionControl.BLOCK)

    def poll(self) -> None:
        for spec, sub, tx in self.mirrors:
            while (s := sub.try_recv()) is not None:
                payload = _check(spec, s)
                if payload is None:
                    self.counters["refused_type"] += 1
                    continue
                tx.send(spec.sample.from_buffer_copy(payload))
                self.counters["relayed_in"] += 1
            tx.update_connections()
        _pump(self.out, self.counters, "relayed_out")

    def close(self) -> None:
        for _, sub, tx in self.mirrors:
            sub.undeclare()
            tx.close()
        for _, rx, pub, _ in self.out:
            rx.close()
            pub.undeclare()
