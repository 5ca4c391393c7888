"""``pliant ros2``: one ROS 2 node on Zenoh, the way rmw_zenoh makes one,
for a running Pliant namespace. Its own process: it reads the services
the loop publishes and writes goals as any tool does, never on the loop's
path.

Out (under ``/<ns>``; every stamp the sample's own ``stamp_ns`` on the
ROS clock, CLOCK_REALTIME):

- ``joint_states`` (sensor_msgs/JointState): the HAL's q_s, q̇_s, τ_s
  with the package's joint names;
- ``joint_commands`` (sensor_msgs/JointState): the commanded torques
  τ_c as efforts;
- ``nominal_joint_states`` (sensor_msgs/JointState): the controller's
  nominal state q_n, q̇_n and τ_task;
- ``end_pose`` (geometry_msgs/PoseStamped): the end frame at q_n, in the
  base frame;
- ``gripper/joint_states`` (sensor_msgs/JointState) when the package has
  a hand: each finger at width / 2;
- ``target_reply`` (std_msgs/String): one JSON line per goal taken from
  the network, accepted or refused with the reason;
- ``bridge_status`` (std_msgs/String): the bridge's counters, JSON, 1 Hz.

In: ``target_joint`` (sensor_msgs/JointState), ``target_pose``
(geometry_msgs/PoseStamped), streamed at the sender's rate, and ``wrench``
(geometry_msgs/WrenchStamped: a push on the simulated plant at the origin
of the link ``header.frame_id``, base axes, for WRENCH_HOLD_S unless
renewed; all zeros releases it); refused unless ``--allow-commands``. Every bad input is dropped with a log line
naming the field and value and counted in ``bridge_status``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from .. import ipc, wire
from ..client import Robot, _qconj, _qmul, _rotation_vector
from . import cdr, relay, rmw

#: Goals faster than this are dropped as an absurd rate (the loop runs at
#: 1 kHz: a faster stream only replaces goals the controller never sees).
MAX_TARGET_RATE_HZ = 1000.0
#: A goal this long after the previous one starts a new stream (reach it
#: as soon as the trajectory's limits allow, arriving at rest).
STREAM_GAP_S = 0.5
#: Goals the bridge remembers to match the controller's replies to.
REPLIES_KEPT = 256
#: How long one ``wrench`` message acts, s of the plant's time: a stream
#: of them holds the push, silence ends it.
WRENCH_HOLD_S = 0.1
#: Samples a Zenoh subscription queues; older ones are dropped.
SUBSCRIPTION_QUEUE = 16


def log(msg: str) -> None:
    print(f"pliant ros2: {msg}", file=sys.stderr, flush=True)


@dataclass
class JointInfo:
    name: str
    lower: float
    upper: float


@dataclass
class RobotInfo:
    """What the bridge needs of the robot package (``pliant ros2`` hands
    it over as JSON, from the package's model)."""

    name: str
    joints: List[JointInfo]
    end_frame: str
    base_frame: str
    fingers: List[str] = field(default_factory=list)
    links: List[str] = field(default_factory=list)

    @staticmethod
    def from_json(text: str) -> "RobotInfo":
        d = json.loads(text)
        return RobotInfo(
            name=d["name"],
            joints=[
                JointInfo(
                    j["name"],
                    -math.inf if j["lower"] is None else float(j["lower"]),
                    math.inf if j["upper"] is None else float(j["upper"]),
                )
                for j in d["joints"]
            ],
            end_frame=d["end_frame"],
            base_frame=d["base_frame"],
            fingers=list(d.get("fingers", [])),
            links=list(d.get("links", [])),
        )


class Publisher:
    """One ROS 2 publisher: its Zenoh publisher, token, GID and count."""

    def __init__(self, session, graph: rmw.Graph, topic: str, type_name: str) -> None:
        import zenoh

        self.fqn = graph.fqn(topic)
        self.key = rmw.topic_key(graph.domain, self.fqn, type_name)
        token = graph.entity_token("MP", self.fqn, type_name, rmw.Qos())
        self.token = session.liveliness().declare_token(token)
        self.gid = rmw.gid_of(token)
        # A slow subscriber drops samples, it does not make the bridge wait.
        self.pub = session.declare_publisher(self.key, congestion_control=zenoh.CongestionControl.DROP)
        self.seq = 0

    def put(self, payload: bytes, stamp_ns: int) -> None:
        self.seq += 1
        self.pub.put(payload, attachment=rmw.attachment(self.seq, stamp_ns, self.gid))

    def close(self) -> None:
        self.pub.undeclare()
        self.token.undeclare()


class Subscription:
    """One ROS 2 subscription: a bounded queue of the samples of its topic,
    whatever their type (a sample of another type or hash is refused by
    name, not lost in silence)."""

    def __init__(self, session, graph: rmw.Graph, topic: str, type_name: str) -> None:
        import zenoh

        self.topic = topic
        self.fqn = graph.fqn(topic)
        self.key = rmw.topic_key(graph.domain, self.fqn, type_name)
        self.any_type = f"{graph.domain}/{self.fqn.strip('/')}/*/*"
        token = graph.entity_token("MS", self.fqn, type_name, rmw.Qos())
        self.token = session.liveliness().declare_token(token)
        self.sub = session.declare_subscriber(self.any_type, zenoh.handlers.RingChannel(SUBSCRIPTION_QUEUE))

    def take(self):
        return self.sub.try_recv()

    def close(self) -> None:
        self.sub.undeclare()
        self.token.undeclare()


def _joint_state(header: cdr.Header, names: List[str], n: int, *arrays) -> bytes:
    m = cdr.JointState(header, names)
    if len(arrays) > 0 and arrays[0] is not None:
        m.position = list(arrays[0][:n])
    if len(arrays) > 1 and arrays[1] is not None:
        m.velocity = list(arrays[1][:n])
    if len(arrays) > 2 and arrays[2] is not None:
        m.effort = list(arrays[2][:n])
    return m.encode()


class Bridge:
    """The node: ``poll`` once per wake-up (``run`` loops it)."""

    def __init__(self, args: argparse.Namespace, info: RobotInfo) -> None:
        import zenoh

        self.args = args
        self.info = info
        self.ns = args.ns or info.name
        self.names = [j.name for j in info.joints]
        self.n = len(self.names)
        self.allow_commands = bool(args.allow_commands)
        self.min_period = 0.0 if args.rate is None else 1.0 / args.rate
        self.counters: Dict[str, int] = OrderedDict(
            published=0,
            targets_taken=0,
            wrenches_taken=0,
            targets_refused_by_controller=0,
            dropped_not_allowed=0,
            dropped_malformed=0,
            dropped_wrong_type=0,
            dropped_joint_names=0,
            dropped_non_finite=0,
            dropped_out_of_limits=0,
            dropped_rate=0,
        )
        # ROS stamps are CLOCK_REALTIME; samples carry CLOCK_MONOTONIC.
        self.realtime_offset = time.clock_gettime_ns(time.CLOCK_REALTIME) - ipc.monotonic_ns()

        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(args.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if args.listen:
            conf.insert_json5("listen/endpoints", json.dumps(args.listen))
        if args.connect:
            conf.insert_json5("connect/endpoints", json.dumps(args.connect))
        # Zenoh's own authentication: peers must present a user and
        # password of the dictionary; the bridge presents its own where
        # the router or peer it connects to asks.
        if args.auth_dictionary:
            conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(args.auth_dictionary)))
        if args.auth_user:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(args.auth_user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(args.auth_password))
        tls_config(conf, args)
        self.session = zenoh.open(conf)
        self.zid = str(self.session.zid())
        self.graph = rmw.Graph(args.domain, self.zid, f"/{self.ns}", args.node_name)
        self.node_token = self.session.liveliness().declare_token(self.graph.node_token())

        P = lambda topic, t: Publisher(self.session, self.graph, topic, t)  # noqa: E731
        self.pub_joint_states = P("joint_states", cdr.JointState.TYPE)
        self.pub_commands = P("joint_commands", cdr.JointState.TYPE)
        self.pub_nominal = P("nominal_joint_states", cdr.JointState.TYPE)
        self.pub_pose = P("end_pose", cdr.PoseStamped.TYPE)
        self.pub_gripper = P("gripper/joint_states", cdr.JointState.TYPE) if info.fingers else None
        self.pub_reply = P("target_reply", cdr.String.TYPE)
        self.pub_status = P("bridge_status", cdr.String.TYPE)
        self.sub_joint = Subscription(self.session, self.graph, "target_joint", cdr.JointState.TYPE)
        self.sub_pose = Subscription(self.session, self.graph, "target_pose", cdr.PoseStamped.TYPE)
        self.sub_wrench = Subscription(self.session, self.graph, "wrench", cdr.WrenchStamped.TYPE)

        self.robot = Robot(
            self.ns,
            iceoryx2_prefix=args.iceoryx2_prefix,
            iceoryx2_config=args.iceoryx2_config,
            node_name="pliant-ros2",
        )
        node = self.robot.node
        self.rx_sensors = ipc.Receiver(node, ipc.sensors(self.ns), ipc.LATEST_BUFFER)
        self.rx_torques = ipc.Receiver(node, ipc.torques(self.ns), ipc.LATEST_BUFFER)
        self.rx_status = ipc.Receiver(node, ipc.status(self.ns), ipc.LATEST_BUFFER)
        self.rx_gripper = ipc.Receiver(node, ipc.gripper(self.ns), ipc.LATEST_BUFFER) if info.fingers else None
        self.rx_replies = ipc.Receiver(node, ipc.setpoint_reply(self.ns), ipc.MAX_BUFFER)
        # Made now, so that the controller is connected to it before the
        # first goal (iceoryx2 delivers to connected subscribers; the
        # history reaches late ones only through update_connections).
        self.tx_setpoint: Optional[ipc.Sender] = (
            ipc.Sender(node, ipc.setpoint(self.ns)) if self.allow_commands else None
        )
        self.tx_wrench: Optional[ipc.Sender] = (
            ipc.Sender(node, ipc.wrench(self.ns)) if self.allow_commands else None
        )
        self.relay: Optional[relay.RobotSide] = (
            relay.RobotSide(
                self.session, node, self.ns, self.allow_commands, {"setpoint": self.tx_setpoint, "wrench": self.tx_wrench}
            )
            if args.relay
            else None
        )
        self._sent: "OrderedDict[int, dict]" = OrderedDict()
        self._last_pub = 0.0
        self._last_status = 0.0
        self._prev_target: Optional[tuple] = None
        self._last_target_at = -math.inf

    # Out.

    def _stamp(self, mono_ns: int) -> int:
        return mono_ns + self.realtime_offset

    def publish_samples(self) -> None:
        s = self.rx_sensors.take_latest()
        now = time.monotonic()
        if s is not None and now - self._last_pub >= self.min_period:
            self._last_pub = now
            n = min(int(s.n_joints), self.n)
            t = self._stamp(s.stamp_ns)
            h = cdr.Header.of_ns(t)
            self.pub_joint_states.put(_joint_state(h, self.names, n, s.q_s, s.qd_s, s.tau_s), t)
            self.counters["published"] += 1
            c = self.rx_torques.take_latest()
            if c is not None:
                tc = self._stamp(c.stamp_ns)
                self.pub_commands.put(
                    _joint_state(cdr.Header.of_ns(tc), self.names, n, None, None, c.tau_c), tc
                )
                self.counters["published"] += 1
            st = self.rx_status.take_latest()
            if st is not None:
                ts = self._stamp(st.stamp_ns)
                hs = cdr.Header.of_ns(ts)
                self.pub_nominal.put(_joint_state(hs, self.names, n, st.q_n, st.qd_n, st.tau_task), ts)
                w, x, y, z = (st.x_n_orientation[i] for i in range(4))
                pose = cdr.PoseStamped(
                    cdr.Header.of_ns(ts, self.info.base_frame),
                    tuple(st.x_n_position[i] for i in range(3)),
                    (x, y, z, w),
                )
                self.pub_pose.put(pose.encode(), ts)
                self.counters["published"] += 2
            if self.rx_gripper is not None and self.pub_gripper is not None:
                g = self.rx_gripper.take_latest()
                if g is not None:
                    tg = self._stamp(g.stamp_ns)
                    half = float(g.width) / 2.0
                    m = cdr.JointState(cdr.Header.of_ns(tg), list(self.info.fingers), [half] * len(self.info.fingers))
                    self.pub_gripper.put(m.encode(), tg)
                    self.counters["published"] += 1
        if now - self._last_status >= 1.0:
            self._last_status = now
            self.pub_status.put(cdr.String(json.dumps(self.status())).encode(), self._stamp(ipc.monotonic_ns()))

    def status(self) -> dict:
        out = dict(self.counters)
        if self.relay is not None:
            out["relay"] = dict(self.relay.counters)
        return out

    # In.

    def _reply(self, source: dict, verdict: str, reason: str = "") -> None:
        body = {"topic": source["topic"], "source": source["source"], "seq": source["seq"], "verdict": verdict}
        if reason:
            body["reason"] = reason
        self.pub_reply.put(cdr.String(json.dumps(body)).encode(), self._stamp(ipc.monotonic_ns()))

    def _drop(self, counter: str, source: dict, why: str) -> None:
        self.counters[counter] += 1
        log(f"dropped {source['topic']} from {source['source']}: {why}")
        self._reply(source, "refused", why)

    def _source(self, topic: str, sample) -> dict:
        seq, gid = 0, ""
        if sample.attachment is not None:
            try:
                seq, _, g = rmw.parse_attachment(sample.attachment.to_bytes())
                gid = g.hex()
            except ValueError:
                pass
        src = sample.source_info
        zid = ""
        if src is not None and getattr(src, "source_id", None) is not None:
            zid = str(src.source_id.zid)
        return {"topic": topic, "source": f"{zid or 'unknown'}/{gid or 'no-gid'}", "seq": seq}

    def _check_type(self, sub: Subscription, sample, source: dict) -> bool:
        key = str(sample.key_expr)
        if key != sub.key:
            got = key.split("/")[-2:]
            self._drop(
                "dropped_wrong_type",
                source,
                f"type {got[0] if got else '?'} with hash {got[1] if len(got) > 1 else '?'}: accepted "
                f"{sub.key.split('/')[-2]} with hash {sub.key.split('/')[-1]}",
            )
            return False
        return True

    def _rate_ok(self, source: dict) -> Optional[float]:
        """Seconds since the previous goal taken (inf for the first of a
        stream), or None when the goals come faster than the loop."""
        now = time.monotonic()
        dt = now - self._last_target_at
        if dt < 1.0 / MAX_TARGET_RATE_HZ:
            self._drop(
                "dropped_rate",
                source,
                f"a goal {dt * 1e3:.3f} ms after the previous: accepted at most {MAX_TARGET_RATE_HZ:g} Hz",
            )
            return None
        self._last_target_at = now
        return dt

    def _sender(self) -> ipc.Sender:
        if self.tx_setpoint is None:
            self.tx_setpoint = ipc.Sender(self.robot.node, ipc.setpoint(self.ns))
        return self.tx_setpoint

    def _send(self, sp: "wire.Setpoint", source: dict) -> None:
        sp.seq = ipc.monotonic_ns()
        sp.stamp_ns = sp.seq
        tx = self._sender()
        tx.update_connections()
        tx.send(sp)
        self.counters["targets_taken"] += 1
        self._sent[sp.seq] = source
        while len(self._sent) > REPLIES_KEPT:
            self._sent.popitem(last=False)
        log(f"took {source['topic']} #{source['seq']} from {source['source']}")

    def _take(self, sub: Subscription, sample, message):
        """(source, the decoded ``message``) of a goal from the network, or
        (source, None) once it was refused: another type, commands not
        enabled, malformed CDR."""
        source = self._source(sub.topic, sample)
        if not self._check_type(sub, sample, source):
            return source, None
        if not self.allow_commands:
            self._drop("dropped_not_allowed", source, "commands from the network are not enabled (pliant ros2 --allow-commands)")
            return source, None
        try:
            return source, message.decode(sample.payload.to_bytes())
        except cdr.CdrError as e:
            self._drop("dropped_malformed", source, f"malformed CDR: {e}")
            return source, None

    def take_joint_target(self, sample) -> None:
        source, m = self._take(self.sub_joint, sample, cdr.JointState)
        if m is None:
            return
        if sorted(m.name) != sorted(self.names) or len(set(m.name)) != len(m.name):
            self._drop("dropped_joint_names", source, f"name = {m.name}: accepted each of {self.names} once")
            return
        if len(m.position) != len(m.name):
            self._drop("dropped_joint_names", source, f"position has {len(m.position)} values: accepted {len(m.name)} (one per name)")
            return
        if m.velocity and len(m.velocity) != len(m.name):
            self._drop("dropped_joint_names", source, f"velocity has {len(m.velocity)} values: accepted 0 or {len(m.name)}")
            return
        for what, vs in (("position", m.position), ("velocity", m.velocity)):
            i = cdr.first_non_finite(vs)
            if i >= 0:
                self._drop("dropped_non_finite", source, f"{what}[{i}] ({m.name[i]}) = {vs[i]}: accepted a finite number")
                return
        order = {name: i for i, name in enumerate(m.name)}
        q = [m.position[order[j]] for j in self.names]
        qd = [m.velocity[order[j]] for j in self.names] if m.velocity else None
        for i, (v, j) in enumerate(zip(q, self.info.joints)):
            if not j.lower <= v <= j.upper:
                self._drop("dropped_out_of_limits", source, f"position of {j.name} = {v} rad: accepted {j.lower} ..= {j.upper}")
                return
        dt = self._rate_ok(source)
        if dt is None:
            return
        sp = wire.Setpoint()
        sp.mode = wire.MODE_JOINT
        sp.n_joints = self.n
        streaming = dt < STREAM_GAP_S and self._prev_target is not None and self._prev_target[0] == "joint"
        if qd is None and streaming:
            qd = [(a - b) / dt for a, b in zip(q, self._prev_target[1])]
        for i in range(self.n):
            sp.q_d[i] = q[i]
            sp.qd_d[i] = qd[i] if qd is not None else 0.0
        sp.reach_in = dt if streaming else 0.0
        self._prev_target = ("joint", q)
        self._send(sp, source)

    def take_pose_target(self, sample) -> None:
        source, m = self._take(self.sub_pose, sample, cdr.PoseStamped)
        if m is None:
            return
        if m.header.frame_id not in ("", self.info.base_frame):
            self._drop(
                "dropped_malformed", source, f"header.frame_id = {m.header.frame_id!r}: accepted {self.info.base_frame!r} (the base frame) or empty"
            )
            return
        values = list(m.position) + list(m.orientation_xyzw)
        i = cdr.first_non_finite(values)
        if i >= 0:
            field_name = ["position.x", "position.y", "position.z", "orientation.x", "orientation.y", "orientation.z", "orientation.w"][i]
            self._drop("dropped_non_finite", source, f"pose.{field_name} = {values[i]}: accepted a finite number")
            return
        x, y, z, w = m.orientation_xyzw
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if abs(norm - 1.0) > 1e-3:
            self._drop("dropped_malformed", source, f"pose.orientation has norm {norm}: accepted a unit quaternion (within 1e-3)")
            return
        dt = self._rate_ok(source)
        if dt is None:
            return
        sp = wire.Setpoint()
        sp.mode = wire.MODE_TASK
        o = (w, x, y, z)
        for k in range(3):
            sp.x_d_position[k] = m.position[k]
        for k in range(4):
            sp.x_d_orientation[k] = o[k]
        streaming = dt < STREAM_GAP_S and self._prev_target is not None and self._prev_target[0] == "pose"
        if streaming:
            p0, o0 = self._prev_target[1]
            v = (np.asarray(m.position) - np.asarray(p0)) / dt
            omega = _rotation_vector(_qmul(np.asarray(o), _qconj(np.asarray(o0)))) / dt
            for k in range(3):
                sp.x_d_linear_velocity[k] = float(v[k])
                sp.x_d_angular_velocity[k] = float(omega[k])
            sp.reach_in = dt
        self._prev_target = ("pose", (tuple(m.position), o))
        self._send(sp, source)

    def take_wrench(self, sample) -> None:
        source, m = self._take(self.sub_wrench, sample, cdr.WrenchStamped)
        if m is None:
            return
        link = m.header.frame_id
        if link not in self.info.links:
            self._drop("dropped_malformed", source, f"header.frame_id = {link!r}: accepted a link of the robot ({', '.join(self.info.links)})")
            return
        values = list(m.force) + list(m.torque)
        i = cdr.first_non_finite(values)
        if i >= 0:
            name = ["force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z"][i]
            self._drop("dropped_non_finite", source, f"wrench.{name} = {values[i]}: accepted a finite number")
            return
        w = wire.Wrench()
        raw = link.encode("utf-8")
        for k, b in enumerate(raw[: wire.LINK_NAME_CAPACITY]):
            w.link_name[k] = b
        for k in range(3):
            w.force[k] = m.force[k]
            w.torque[k] = m.torque[k]
        # All zeros releases the push at once.
        w.duration_ns = 0 if all(v == 0.0 for v in values) else round(WRENCH_HOLD_S * 1e9)
        w.seq = ipc.monotonic_ns()
        w.stamp_ns = w.seq
        assert self.tx_wrench is not None  # made with --allow-commands
        self.tx_wrench.update_connections()
        self.tx_wrench.send(w)
        self.counters["wrenches_taken"] += 1
        log(f"took wrench #{source['seq']} on {link} from {source['source']}")
        self._reply(source, "accepted")

    def forward_replies(self) -> None:
        while (r := self.rx_replies.take_next()) is not None:
            source = self._sent.pop(r.setpoint_seq, None)
            if source is None:
                continue  # another tool's goal
            if r.verdict == wire.SETPOINT_REPLY_ACCEPTED:
                self._reply(source, "accepted")
            else:
                self.counters["targets_refused_by_controller"] += 1
                self._reply(source, "refused", r.text())

    def poll(self, timeout: float) -> None:
        try:
            self.rx_sensors.wait_event(timeout)
        except Exception as e:  # iceoryx2's wait ends on a signal: stop is due
            if "Interrupt" not in type(e).__name__ + str(e):
                raise
        self.publish_samples()
        while (s := self.sub_joint.take()) is not None:
            self.take_joint_target(s)
        while (s := self.sub_pose.take()) is not None:
            self.take_pose_target(s)
        while (s := self.sub_wrench.take()) is not None:
            self.take_wrench(s)
        self.forward_replies()
        for tx in (self.tx_setpoint, self.tx_wrench):
            if tx is not None:
                tx.update_connections()
        if self.relay is not None:
            self.relay.poll()

    def close(self) -> None:
        for p in (self.pub_joint_states, self.pub_commands, self.pub_nominal, self.pub_pose, self.pub_gripper, self.pub_reply, self.pub_status):
            if p is not None:
                p.close()
        self.sub_joint.close()
        self.sub_pose.close()
        self.sub_wrench.close()
        if self.relay is not None:
            self.relay.close()
        self.node_token.undeclare()
        for rx in (self.rx_sensors, self.rx_torques, self.rx_status, self.rx_gripper, self.rx_replies, self.tx_setpoint, self.tx_wrench):
            if rx is not None:
                rx.close()
        self.robot.close()
        self.session.close()


def tls_config(conf, args: argparse.Namespace) -> None:
    """Zenoh's TLS with client certificates (mutual TLS): the bridge
    shows its certificate on its tls/ endpoints, both ways, and takes only
    peers whose certificate the CA signed."""
    if not args.tls_ca:
        return
    for k, v in (
        ("root_ca_certificate", args.tls_ca),
        ("listen_certificate", args.tls_cert),
        ("listen_private_key", args.tls_key),
        ("connect_certificate", args.tls_cert),
        ("connect_private_key", args.tls_key),
    ):
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(str(v)))
    conf.insert_json5("transport/link/tls/enable_mtls", "true")


def add_tls_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tls-ca", default=None, help="the CA certificate (PEM) that signs every peer's certificate; with --tls-cert and --tls-key: mutual TLS on tls/ endpoints")
    p.add_argument("--tls-cert", default=None, help="this side's certificate (PEM)")
    p.add_argument("--tls-key", default=None, help="this side's private key (PEM)")


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="pliant ros2",
        description="A ROS 2 node (rmw_zenoh's wire format) for a running Pliant namespace. Started by `pliant ros2`, which checks the options and hands over the robot.",
    )
    p.add_argument("--robot-info", required=True, help="the robot package's joints, limits and frames, JSON (from `pliant ros2`)")
    p.add_argument("--ns", default=None, help="the robot namespace (default: the package's name); also the ROS namespace")
    p.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID, 0 ..= 232")
    p.add_argument("--connect", action="append", default=[], help="a Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (a router); repeatable")
    p.add_argument("--listen", action="append", default=[], help="a Zenoh endpoint to listen on; repeatable")
    p.add_argument("--mode", default="peer", choices=["peer", "client"], help="the Zenoh session's mode")
    p.add_argument("--rate", type=float, default=None, help="most samples per second per topic, Hz (default: every sample, the loop's rate)")
    p.add_argument("--allow-commands", action="store_true", help="take goals from the network (refused otherwise)")
    p.add_argument("--relay", action="store_true", help="also relay Pliant's own services for `pliant remote` on another host")
    p.add_argument("--node-name", default="pliant_bridge", help="the ROS node's name")
    p.add_argument("--auth-dictionary", default=None, help="a file of USER:PASSWORD lines: only peers presenting one of them connect")
    p.add_argument("--auth-user", default=None, help="the user this bridge presents")
    p.add_argument("--auth-password-file", default=None, help="a file holding the password this bridge presents (first line)")
    p.add_argument("--iceoryx2-prefix", default=None)
    p.add_argument("--iceoryx2-config", default=None)
    p.add_argument("--duration", type=float, default=None, help="stop after this long, s (default: until SIGINT or SIGTERM)")
    add_tls_args(p)
    return p.parse_args(argv)


def main(argv: Optional[List[str]] = None) -> int:
    args = parse_args(argv)
    args.auth_password = None
    if (args.auth_user is None) != (args.auth_password_file is None):
        log("--auth-user and --auth-password-file go together")
        return 2
    if args.auth_password_file is not None:
        try:
            with open(args.auth_password_file, encoding="utf-8") as f:
                args.auth_password = f.readline().rstrip("\r\n")
        except OSError as e:
            log(f"--auth-password-file {args.auth_password_file}: {e}")
            return 2
    try:
        info = RobotInfo.from_json(args.robot_info)
    except (ValueError, KeyError, TypeError) as e:
        log(f"--robot-info: {e}")
        return 2
    try:
        import zenoh  # noqa: F401
    except ImportError:
        log("the Python package eclipse-zenoh is missing: pip install './python[ros2]' (eclipse-zenoh==1.10.2)")
        return 1
    stop = [False]

    def on_signal(signum, frame):  # noqa: ARG001
        stop[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        bridge = Bridge(args, info)
    except Exception as e:  # zenoh and iceoryx2 raise their own classes
        log(f"cannot start: {type(e).__name__}: {e}")
        return 1
    endpoints = ", ".join(args.listen + args.connect) or "Zenoh's defaults"
    log(
        f"node /{bridge.ns}/{args.node_name} on domain {args.domain} ({endpoints}; zid {bridge.zid}); "
        f"commands from the network {'taken' if bridge.allow_commands else 'refused'}; "
        f"{'peers authenticated by ' + str(args.auth_dictionary) if args.auth_dictionary else 'no password required'}; "
        f"{'mutual TLS, peers signed by ' + str(args.tls_ca) if args.tls_ca else 'no TLS'}"
    )
    end = math.inf if args.duration is None else time.monotonic() + args.duration
    try:
        while not stop[0] and time.monotonic() < end:
            bridge.poll(0.01)
    finally:
        log("stopped: " + json.dumps(bridge.status()))
        bridge.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
