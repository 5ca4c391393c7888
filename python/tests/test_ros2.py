"""`pliant ros2` checked with parts that are not ours: eclipse-zenoh (the
Zenoh a ROS 2 graph with rmw_zenoh runs on) subscribes to the exact
rmw_zenoh key expressions and reads the graph's liveliness tokens, and
rosbags (its own CDR and RIHS01 code) decodes what the bridge publishes
and encodes the goals sent to it. A real-time system, the bridge as its
own process (`pliant ros2`, the command a user types), a Zenoh peer per
test on loopback."""

from __future__ import annotations

import json
import shlex
import shutil
import math
import socket
import struct
import subprocess
import sys
import time
from typing import Callable, List, Optional

import pytest

zenoh = pytest.importorskip("zenoh")
typesys = pytest.importorskip("rosbags.typesys")

from conftest import REPO, child_env, pliant_bin, stop  # noqa: E402
from pliant.ros2 import cdr, rmw  # noqa: E402

TS = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
GEN3_JOINTS = [f"joint_{i}" for i in range(1, 8)]
#: Longest the bridge or the arm may take (a debug build on a loaded
#: machine: a bound for a hang, not a timing check).
WAIT_S = 30.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dds(t: str) -> str:
    pkg, _, name = t.split("/")
    return f"{pkg}::msg::dds_::{name}_"


def key(ns: str, topic: str, t: str, rihs: Optional[str] = None) -> str:
    """The rmw_zenoh key, written here from its documented form with
    rosbags' hash (not from pliant.ros2.rmw)."""
    return f"0/{ns}/{topic}/{dds(t)}/{rihs or TS.hash_rihs01(t)}"


def attachment(seq: int) -> bytes:
    return struct.pack("<qq", seq, time.time_ns()) + bytes([16]) + bytes(range(16))


class Peer:
    """A Zenoh peer on loopback, connected to the bridge."""

    def __init__(self, port: int, auth: Optional[tuple] = None) -> None:
        conf = zenoh.Config()
        if auth is not None:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(auth[0]))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(auth[1]))
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
        self.session = zenoh.open(conf)

    def tokens(self) -> List[str]:
        return [str(r.ok.key_expr) for r in self.session.liveliness().get("@ros2_lv/**", timeout=2.0) if r.ok]

    def subscribe(self, k: str):
        return self.session.declare_subscriber(k, zenoh.handlers.RingChannel(64))

    def put(self, k: str, payload: bytes, seq: int) -> None:
        self.session.put(k, payload, attachment=attachment(seq))

    def close(self) -> None:
        self.session.close()


def until(what: str, f: Callable[[], object], timeout: float = WAIT_S):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = f()
        if v:
            return v
        time.sleep(0.02)
    pytest.fail(f"{what}: not within {timeout} s")


@pytest.fixture
def bridge(module_system, tmp_path):
    """``bridge(*extra)``: `pliant ros2` on a loopback port for the
    module's real-time Gen3 system (one for every test: a system's start
    is most of a test's time); returns (system, peer, log). The bridge is
    stopped after the test and must exit 0."""
    started = []

    def start(*extra: str, auth: Optional[tuple] = None):
        s = module_system
        port = free_port()
        log = tmp_path / "ros2.log"
        args = [str(pliant_bin()), "ros2", "--ns", s.ns, "--iceoryx2-prefix", s.prefix]
        args += ["--listen", f"tcp/127.0.0.1:{port}", "--python", sys.executable, *extra]
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                args, stdout=out, stderr=subprocess.STDOUT, env=child_env(), cwd=REPO, start_new_session=True
            )
        peer = Peer(port, auth)
        started.append((proc, peer, log))
        s.port = port
        node = f"/%{s.ns}/pliant_bridge"
        until("the bridge's node token", lambda: any(t.endswith(node) and "/NN/" in t for t in peer.tokens()))
        return s, peer, log

    yield start
    for proc, peer, log in started:
        peer.close()
        code = stop(proc)
        assert code == 0, log.read_text()


def test_the_type_hashes_and_cdr_are_rosbags():
    for t, (mangled, rihs) in rmw.TYPES.items():
        assert mangled == dds(t) and rihs == TS.hash_rihs01(t), t
    js = cdr.JointState(cdr.Header(12, 34, "base"), ["a", "bc"], [1.0, -2.5], [], [0.5, 0.25])
    m = TS.deserialize_cdr(js.encode(), "sensor_msgs/msg/JointState")
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (12, 34, "base")
    assert list(m.name) == ["a", "bc"] and list(m.position) == [1.0, -2.5]
    assert list(m.velocity) == [] and list(m.effort) == [0.5, 0.25]
    ps = cdr.PoseStamped(cdr.Header(1, 2, "world"), (0.1, 0.2, 0.3), (0.0, 0.0, 0.6, 0.8))
    m = TS.deserialize_cdr(ps.encode(), "geometry_msgs/msg/PoseStamped")
    assert (m.pose.position.x, m.pose.position.z, m.pose.orientation.z, m.pose.orientation.w) == (0.1, 0.3, 0.6, 0.8)
    # And back: rosbags' bytes through our decoder.
    msg = TS.types["sensor_msgs/msg/JointState"](
        header=TS.types["std_msgs/msg/Header"](
            stamp=TS.types["builtin_interfaces/msg/Time"](sec=5, nanosec=6), frame_id="x"
        ),
        name=["j1", "j2", "j3"],
        position=__import__("numpy").array([0.1, 0.2, 0.3]),
        velocity=__import__("numpy").array([]),
        effort=__import__("numpy").array([]),
    )
    back = cdr.JointState.decode(bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
    assert back.name == ["j1", "j2", "j3"] and back.position == [0.1, 0.2, 0.3] and back.header.sec == 5


def test_ros2_sees_the_node_its_topics_and_the_joint_states(bridge):
    s, peer, _ = bridge()
    ns = s.ns
    tokens = peer.tokens()
    zid_node = [t for t in tokens if t.endswith(f"/NN/%/%{ns}/pliant_bridge")]
    assert len(zid_node) == 1, tokens
    for topic, t in (
        ("joint_states", "sensor_msgs/msg/JointState"),
        ("joint_commands", "sensor_msgs/msg/JointState"),
        ("nominal_joint_states", "sensor_msgs/msg/JointState"),
        ("end_pose", "geometry_msgs/msg/PoseStamped"),
    ):
        want = f"/MP/%/%{ns}/pliant_bridge/%{ns}%{topic}/{dds(t)}/{TS.hash_rihs01(t)}/"
        assert any(want in tok for tok in tokens), (want, tokens)
    for topic in ("target_joint", "target_pose"):
        assert any(f"/MS/%/%{ns}/pliant_bridge/%{ns}%{topic}/" in tok for tok in tokens), tokens
    sub = peer.subscribe(key(ns, "joint_states", "sensor_msgs/msg/JointState"))
    sample = until("a joint_states sample", sub.try_recv)
    m = TS.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
    assert list(m.name) == GEN3_JOINTS
    q = s.robot.sensors().q_s
    assert all(abs(a - b) < 1e-3 for a, b in zip(m.position, q)), (list(m.position), q)
    assert len(m.velocity) == 7 and len(m.effort) == 7
    # Stamped on the ROS clock (CLOCK_REALTIME), within the test's run.
    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    assert abs(stamp - time.time()) < 60, stamp
    # The attachment rmw_zenoh requires: seq, timestamp, 16-byte gid.
    raw = sample.attachment.to_bytes()
    assert len(raw) == 33 and raw[16] == 16, raw.hex()
    seq1 = struct.unpack_from("<q", raw)[0]
    later = until("a later sample", sub.try_recv)
    assert struct.unpack_from("<q", later.attachment.to_bytes())[0] > seq1
    pose_sub = peer.subscribe(key(ns, "end_pose", "geometry_msgs/msg/PoseStamped"))
    p = TS.deserialize_cdr(until("an end_pose", pose_sub.try_recv).payload.to_bytes(), "geometry_msgs/msg/PoseStamped")
    o = p.pose.orientation
    assert abs(math.sqrt(o.x**2 + o.y**2 + o.z**2 + o.w**2) - 1.0) < 1e-6
    assert 0.2 < math.dist((0, 0, 0), (p.pose.position.x, p.pose.position.y, p.pose.position.z)) < 1.5


def joint_target(q: List[float], names: List[str] = GEN3_JOINTS) -> bytes:
    np = __import__("numpy")
    msg = TS.types["sensor_msgs/msg/JointState"](
        header=TS.types["std_msgs/msg/Header"](stamp=TS.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
        name=names,
        position=np.array(q, dtype=np.float64),
        velocity=np.array([], dtype=np.float64),
        effort=np.array([], dtype=np.float64),
    )
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


class Replies:
    """Every ``target_reply`` seen, kept: a wait for one reply must not
    lose the others it read."""

    def __init__(self, peer: Peer, ns: str) -> None:
        self.sub = peer.subscribe(key(ns, "target_reply", "std_msgs/msg/String"))
        self.seen: List[dict] = []

    def wait(self, seq: int) -> dict:
        def one():
            while (r := self.sub.try_recv()) is not None:
                self.seen.append(json.loads(TS.deserialize_cdr(r.payload.to_bytes(), "std_msgs/msg/String").data))
            return next((r for r in self.seen if r["seq"] == seq), None)

        return until(f"the reply to goal #{seq}", one)


def test_a_target_joint_from_ros_moves_the_arm(bridge):
    s, peer, log = bridge("--allow-commands")
    replies = Replies(peer, s.ns)
    q0 = list(s.robot.sensors().q_s)
    goal = list(q0)
    goal[3] += 0.2
    # Named out of order: the bridge maps names, not positions.
    order = [6, 5, 4, 3, 2, 1, 0]
    target = key(s.ns, "target_joint", "sensor_msgs/msg/JointState")
    peer.put(target, joint_target([goal[i] for i in order], [GEN3_JOINTS[i] for i in order]), 1)
    r = replies.wait(1)
    assert r["verdict"] == "accepted", r
    until("joint 4 at the goal", lambda: abs(s.robot.truth().q[3] - goal[3]) < 0.01)
    assert all(abs(s.robot.truth().q[j] - q0[j]) < 0.01 for j in (0, 1, 2, 4, 5, 6))
    assert "took target_joint #1 from" in log.read_text()


def test_bad_input_from_the_network_is_refused_and_counted(bridge):
    s, peer, log = bridge("--allow-commands")
    replies = Replies(peer, s.ns)
    status_sub = peer.subscribe(key(s.ns, "bridge_status", "std_msgs/msg/String"))
    target = key(s.ns, "target_joint", "sensor_msgs/msg/JointState")
    q = list(s.robot.sensors().q_s)
    taken_before = s.robot.status().setpoint_seq
    cases = [
        (target, b"\x00\x01\x00\x00\x07", "malformed CDR"),
        (target, b"\x01\x02\x03\x04" + joint_target(q)[4:], "encapsulation header"),
        (key(s.ns, "target_joint", "sensor_msgs/msg/JointState", "RIHS01_" + "0" * 64), joint_target(q), "hash RIHS01_000"),
        (target, joint_target(q[:6], GEN3_JOINTS[:6]), "name = "),
        (target, joint_target(q, ["joint_1"] * 7), "name = "),
        (target, joint_target([math.nan] + q[1:]), "position[0] (joint_1) = nan"),
        (target, joint_target([q[0], 5.0] + q[2:]), "position of joint_2 = 5.0 rad: accepted"),
    ]
    for i, (k, payload, why) in enumerate(cases, start=10):
        peer.put(k, payload, i)
        r = replies.wait(i)
        assert r["verdict"] == "refused" and why in r["reason"], (why, r)
        assert why.split(" = ")[0] in log.read_text() or why in log.read_text()
    # A burst faster than the loop: 20 goals back to back. How far apart
    # two of them reach the bridge is the machine's business (a loaded
    # one may space two by more than 1 ms), and replies to a burst may be
    # dropped on the way back (zenoh's default congestion control), so the
    # test asks only that the burst had goals refused for their rate.
    # The bridge's own count (bridge_status, below) says some were dropped
    # for their rate; every refusal of the burst that reached us says why.
    burst = range(30, 50)
    for i in burst:
        peer.put(target, joint_target(q), i)
    status = until(
        "a bridge_status with the counts",
        lambda: next(
            (
                st
                for st in (
                    json.loads(TS.deserialize_cdr(x.payload.to_bytes(), "std_msgs/msg/String").data)
                    for x in iter(status_sub.try_recv, None)
                )
                if st["dropped_rate"] >= 1
            ),
            None,
        ),
    )
    assert status["dropped_malformed"] == 2 and status["dropped_wrong_type"] == 1, status
    assert status["dropped_joint_names"] == 2 and status["dropped_non_finite"] == 1, status
    assert status["dropped_out_of_limits"] == 1, status
    # Only goals of the burst reached the controller, each taken or
    # dropped for its rate.
    assert 1 <= status["targets_taken"] <= len(burst) - 1, status
    assert status["targets_taken"] + status["dropped_rate"] <= len(burst), status
    assert s.robot.status().setpoint_seq != taken_before
    while (r := replies.sub.try_recv()) is not None:
        replies.seen.append(json.loads(TS.deserialize_cdr(r.payload.to_bytes(), "std_msgs/msg/String").data))
    refused = [r for r in replies.seen if r["seq"] in burst and r["verdict"] == "refused"]
    assert all("accepted at most 1000 Hz" in r["reason"] for r in refused), refused


def test_commands_are_refused_unless_the_operator_allows_them(bridge):
    s, peer, log = bridge()
    replies = Replies(peer, s.ns)
    q = list(s.robot.sensors().q_s)
    before = s.robot.status().setpoint_seq
    q[3] += 0.2
    peer.put(key(s.ns, "target_joint", "sensor_msgs/msg/JointState"), joint_target(q), 7)
    r = replies.wait(7)
    assert r["verdict"] == "refused" and "--allow-commands" in r["reason"], r
    time.sleep(0.5)
    assert s.robot.status().setpoint_seq == before
    assert "commands from the network refused" in log.read_text()


def test_bad_options_name_the_value_and_the_range():
    for args, want in (
        (["--rate", "5000"], "--rate 5000 Hz: accepted 0 < HZ <= 1000"),
        (["--domain", "300"], "--domain 300: accepted 0..=232"),
        (["--connect", "localhost:7447"], '--connect "localhost:7447": accepted PROTO/ADDRESS'),
    ):
        out = subprocess.run([str(pliant_bin()), "ros2", *args], capture_output=True, text=True, timeout=60, env=child_env())
        assert out.returncode == 2 and want in out.stderr, (args, out.stderr)


def readme_line() -> List[str]:
    """The README's `pliant ros2` line marked as run here, its words."""
    mark = "# run by python/tests/test_ros2.py"
    lines = [l for l in (REPO / "README.md").read_text().splitlines() if mark in l]
    assert len(lines) == 1, lines
    cmd = lines[0].split("#", 1)[0].strip()
    assert cmd.endswith("&"), cmd
    return shlex.split(cmd[:-1])


def test_the_readme_command_runs_as_written(start_system, tmp_path):
    # The README's system: the Gen3 in its own namespace (the default),
    # in an iceoryx2 prefix of its own, as a user's shell would give it.
    s = start_system("ros2readme", timing="realtime", ns="gen3")
    words = readme_line()
    assert words[0] == "pliant", words
    port = int(words[words.index("--listen") + 1].rsplit(":", 1)[1])
    env = child_env()
    env["PLIANT_IOX2_PREFIX"] = s.prefix
    env["PLIANT_PYTHON"] = sys.executable
    log = tmp_path / "readme-ros2.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [str(pliant_bin()), *words[1:]], stdout=out, stderr=subprocess.STDOUT, env=env, cwd=REPO, start_new_session=True
        )
    peer = None
    try:
        peer = Peer(port)
        sub = peer.subscribe(key("gen3", "joint_states", "sensor_msgs/msg/JointState"))
        m = TS.deserialize_cdr(until("a joint_states sample", sub.try_recv).payload.to_bytes(), "sensor_msgs/msg/JointState")
        assert list(m.name) == GEN3_JOINTS
        replies = Replies(peer, "gen3")
        peer.put(key("gen3", "target_joint", "sensor_msgs/msg/JointState"), joint_target(list(m.position)), 3)
        assert replies.wait(3)["verdict"] == "accepted"
    finally:
        if peer is not None:
            peer.close()
        code = stop(proc)
    assert code == 0, log.read_text()


def wrench(link: str, force, torque=(0.0, 0.0, 0.0)) -> bytes:
    T = TS.types
    v = T["geometry_msgs/msg/Vector3"]
    msg = T["geometry_msgs/msg/WrenchStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=link),
        wrench=T["geometry_msgs/msg/Wrench"](force=v(x=force[0], y=force[1], z=force[2]), torque=v(x=torque[0], y=torque[1], z=torque[2])),
    )
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


def test_a_wrench_from_ros_pushes_the_simulated_arm(bridge):
    s, peer, _ = bridge("--allow-commands")
    replies = Replies(peer, s.ns)
    k = key(s.ns, "wrench", "geometry_msgs/msg/WrenchStamped")
    peer.put(k, wrench("no_such_link", (0.0, 0.0, -20.0)), 1)
    r = replies.wait(1)
    assert r["verdict"] == "refused" and "header.frame_id = 'no_such_link'" in r["reason"], r
    pushed = []

    def push_and_look():
        peer.put(k, wrench("end_effector_link", (0.0, 0.0, -20.0)), 2 + len(pushed))
        pushed.append(1)
        return any(abs(v) > 1.0 for v in s.robot.truth().tau_ext)

    until("the plant's external torque from the wrench", push_and_look)
    assert replies.wait(2)["verdict"] == "accepted"
    # Silence (or zeros) ends the push.
    peer.put(k, wrench("end_effector_link", (0.0, 0.0, 0.0)), 999)
    until("the push released", lambda: all(abs(v) < 1e-9 for v in s.robot.truth().tau_ext))


def test_an_unauthenticated_peer_s_goal_is_not_taken_an_authenticated_one_s_is(bridge, tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("operator:correct horse\n")
    s, peer, log = bridge("--allow-commands", "--auth-dictionary", str(users), auth=("operator", "correct horse"))
    target = key(s.ns, "target_joint", "sensor_msgs/msg/JointState")
    q = list(s.robot.sensors().q_s)
    before = s.robot.status().setpoint_seq
    for who, auth in (("nobody", None), ("a wrong password", ("operator", "wrong"))):
        stranger = Peer(s.port, auth)
        try:
            time.sleep(0.3)
            moved = list(q)
            moved[3] += 0.2
            stranger.put(target, joint_target(moved), 40)
            # Nothing of the bridge reaches it either.
            sub = stranger.subscribe(key(s.ns, "joint_states", "sensor_msgs/msg/JointState"))
            # 500 samples' worth of the loop: none may arrive.
            time.sleep(0.5)
            assert sub.try_recv() is None, who
        finally:
            stranger.close()
        assert s.robot.status().setpoint_seq == before, who
    assert "took target_joint" not in log.read_text()
    replies = Replies(peer, s.ns)
    q[3] += 0.1
    peer.put(target, joint_target(q), 41)
    assert replies.wait(41)["verdict"] == "accepted"
    assert "took target_joint #41" in log.read_text()


def view_shows_sensors(there: List[str], env: dict, tmp_path) -> int:
    """`pliant view` on the remote side, and a Foxglove WebSocket client of
    it (the `websockets` package, not ours): the sensors messages it got
    (three: a live view sends a few a second, not the loop's rate)."""
    import asyncio

    websockets = pytest.importorskip("websockets")
    log = tmp_path / "view.log"
    with open(log, "wb") as out:
        view = subprocess.Popen(
            [str(pliant_bin()), "view", "--port", "0", "--quiet", *there],
            stdout=out, stderr=subprocess.STDOUT, env=env, cwd=REPO, start_new_session=True,
        )
    try:
        line = until("view's url", lambda: next((l for l in log.read_text().splitlines() if l.startswith("view: url=")), None))
        port = int(line.split("port=")[1].split()[0])

        async def client() -> int:
            async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
                got, subscribed = 0, False
                while got < 3:
                    m = await asyncio.wait_for(ws.recv(), WAIT_S)
                    if isinstance(m, str):
                        d = json.loads(m)
                        ids = [c["id"] for c in d.get("channels", []) if c["topic"].endswith("/hal/sensors")]
                        if d.get("op") == "advertise" and ids and not subscribed:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ids[0]}]}))
                            subscribed = True
                    else:
                        got += 1
                return got

        return asyncio.run(client())
    finally:
        stop(view)


def test_a_remote_host_sees_and_steers_the_robot_through_zenoh_alone(bridge, tmp_path):
    """Two "hosts" on loopback: the system in one iceoryx2 prefix, and a
    second prefix that shares nothing with it but Zenoh. `pliant status`,
    `record`, `set`, `push` and `view` on the second side work as on the
    first."""
    from conftest import leftovers, unique
    from pliant import ipc

    s, _, blog = bridge("--relay", "--allow-commands")
    _, remote_prefix = unique("remote")
    env = child_env()
    rlog = tmp_path / "remote.log"
    args = [str(pliant_bin()), "remote", "--ns", s.ns, "--iceoryx2-prefix", remote_prefix]
    args += ["--connect", f"tcp/127.0.0.1:{s.port}", "--python", sys.executable]
    with open(rlog, "wb") as out:
        remote = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=REPO, start_new_session=True)
    there = ["--ns", s.ns, "--iceoryx2-prefix", remote_prefix]

    def run(*words: str, timeout: float = 120):
        return subprocess.run([str(pliant_bin()), *words, *there], capture_output=True, text=True, timeout=timeout, env=env)

    try:
        out = until(
            "pliant status on the remote side showing the controller",
            lambda: (r := run("status")).returncode == 0 and "controller: Running" in r.stdout and r,
        )
        assert "remote       alive" in out.stdout, out.stdout
        mcap = tmp_path / "remote.mcap"
        rec = run("record", "--duration", "1", "--out", str(mcap))
        assert mcap.is_file() and mcap.stat().st_size > 0, rec.stderr
        line = next(l for l in rec.stdout.splitlines() if "/hal/sensors" in l)
        assert int(line.split()[1]) >= 900, rec.stdout
        q = list(s.robot.sensors().q_s)
        q[3] += 0.15
        r = run("set", "joint", ",".join(str(v) for v in q))
        assert r.returncode == 0 and "accepted" in r.stdout, (r.stdout, r.stderr)
        until("joint 4 at the remote's goal", lambda: abs(s.robot.truth().q[3] - q[3]) < 0.01)
        r = run("push", "--frame", "end_effector_link", "--force", "0,0,-10", "--duration", "0.3")
        assert r.returncode == 0, (r.stdout, r.stderr)
        assert "took pliant/" + s.ns + "/tools/wrench" in blog.read_text()
        assert "took pliant/" + s.ns + "/tools/setpoint" in blog.read_text()
        assert view_shows_sensors(there, env, tmp_path) >= 3
    finally:
        code = stop(remote)
        cfg = ipc.config(prefix=remote_prefix)
        ipc.release_prefix(cfg)
    assert code == 0, rlog.read_text()
    assert leftovers(remote_prefix) == [], leftovers(remote_prefix)


def test_a_relayed_sample_of_a_mismatched_build_is_refused(bridge):
    s, peer, log = bridge("--relay", "--allow-commands")
    status_sub = peer.subscribe(key(s.ns, "bridge_status", "std_msgs/msg/String"))
    before = s.robot.status().setpoint_seq
    # Another layout version of the setpoint, as an older build would send.
    peer.session.put(f"pliant/{s.ns}/setpoint", bytes(392), attachment=b"pliant/Setpoint/v0")

    def refused():
        for x in iter(status_sub.try_recv, None):
            st = json.loads(TS.deserialize_cdr(x.payload.to_bytes(), "std_msgs/msg/String").data)
            if st["relay"]["refused_type"] >= 1:
                return st
        return None

    st = until("the refusal counted", refused)
    assert st["relay"]["relayed_in"] == 0, st
    assert "type pliant/Setpoint/v0 of 392 bytes; accepted pliant/Setpoint/" in log.read_text()
    assert s.robot.status().setpoint_seq == before


def test_rate_caps_what_goes_out(bridge):
    """``--rate 50``: at most one joint_states per 20 ms of the bridge's
    clock, so consecutive samples' own stamps lie at least most of that
    apart (the loop's 1 ms samples in between are not sent); their
    sequence numbers still count one by one."""
    s, peer, _ = bridge("--rate", "50")
    sub = peer.subscribe(key(s.ns, "joint_states", "sensor_msgs/msg/JointState"))
    got = []
    until("ten joint_states", lambda: (x := sub.try_recv()) is not None and got.append(x) is None and len(got) >= 10)
    stamps = []
    for x in got:
        m = TS.deserialize_cdr(x.payload.to_bytes(), "sensor_msgs/msg/JointState")
        stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert min(gaps) >= 10_000_000, gaps
    seqs = [struct.unpack_from("<q", x.attachment.to_bytes())[0] for x in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), seqs


def test_a_target_pose_from_ros_moves_the_end_frame(bridge):
    s, peer, _ = bridge("--allow-commands")
    replies = Replies(peer, s.ns)
    pose_sub = peer.subscribe(key(s.ns, "end_pose", "geometry_msgs/msg/PoseStamped"))

    def pose():
        x = None
        while (y := pose_sub.try_recv()) is not None:
            x = y
        return x and TS.deserialize_cdr(x.payload.to_bytes(), "geometry_msgs/msg/PoseStamped")

    p0 = until("an end_pose", pose)
    T = TS.types
    goal = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=p0.header.frame_id),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p0.pose.position.x, y=p0.pose.position.y, z=p0.pose.position.z + 0.03),
            orientation=p0.pose.orientation,
        ),
    )
    peer.put(key(s.ns, "target_pose", "geometry_msgs/msg/PoseStamped"), bytes(TS.serialize_cdr(goal, "geometry_msgs/msg/PoseStamped")), 5)
    assert replies.wait(5)["verdict"] == "accepted"
    until("the end frame 3 cm higher", lambda: (p := pose()) and abs(p.pose.position.z - (p0.pose.position.z + 0.03)) < 0.003)


def test_through_a_zenoh_router_as_a_ros_2_graph_runs(module_system, tmp_path):
    """rmw_zenoh's topology: every session connects to a router
    (`rmw_zenohd`; here a Zenoh router of eclipse-zenoh's own), not to each
    other. The bridge joins with --connect, as the README's robot host
    does, and a peer of the router sees its node and its joint_states."""
    s = module_system
    port = free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    router = zenoh.open(conf)
    log = tmp_path / "ros2-router.log"
    args = [str(pliant_bin()), "ros2", "--ns", s.ns, "--iceoryx2-prefix", s.prefix]
    args += ["--connect", f"tcp/127.0.0.1:{port}", "--python", sys.executable]
    with open(log, "wb") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=child_env(), cwd=REPO, start_new_session=True)
    peer = None
    try:
        peer = Peer(port)
        node = f"/%{s.ns}/pliant_bridge"
        until("the bridge's node token through the router", lambda: any(t.endswith(node) for t in peer.tokens()))
        sub = peer.subscribe(key(s.ns, "joint_states", "sensor_msgs/msg/JointState"))
        m = TS.deserialize_cdr(until("joint_states through the router", sub.try_recv).payload.to_bytes(), "sensor_msgs/msg/JointState")
        assert list(m.name) == GEN3_JOINTS
    finally:
        if peer is not None:
            peer.close()
        code = stop(proc)
        router.close()
    assert code == 0, log.read_text()


def certificates(d) -> dict:
    """A CA, and a certificate and key it signed for the bridge and for a
    peer, and one it did not sign (openssl, for localhost and 127.0.0.1)."""
    openssl = shutil.which("openssl")
    assert openssl, "openssl not found: .ci/run installs it (Debian's openssl)"

    def run(*a: str) -> None:
        subprocess.run([openssl, *a], check=True, capture_output=True, timeout=60)

    out = {}
    for ca in ("ca", "other_ca"):
        run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", f"/CN={ca}",
            "-keyout", str(d / f"{ca}.key"), "-out", str(d / f"{ca}.pem"))
    ext = d / "san.ext"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for name, ca in (("bridge", "ca"), ("peer", "ca"), ("stranger", "other_ca")):
        run("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost",
            "-keyout", str(d / f"{name}.key"), "-out", str(d / f"{name}.csr"))
        run("x509", "-req", "-in", str(d / f"{name}.csr"), "-CA", str(d / f"{ca}.pem"), "-CAkey", str(d / f"{ca}.key"),
            "-CAcreateserial", "-days", "2", "-extfile", str(ext), "-out", str(d / f"{name}.pem"))
        out[name] = (d / f"{name}.pem", d / f"{name}.key")
    out["ca"] = d / "ca.pem"
    return out


def tls_peer(port: int, ca, cert=None) -> Peer:
    p = Peer.__new__(Peer)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([f"tls/localhost:{port}"]))
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
    conf.insert_json5("transport/link/tls/enable_mtls", "true")
    if cert is not None:
        conf.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(cert[0])))
        conf.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(cert[1])))
    p.session = zenoh.open(conf)
    return p


def test_with_mutual_tls_only_a_peer_with_a_signed_certificate_gets_in(module_system, tmp_path):
    s = module_system
    c = certificates(tmp_path)
    port = free_port()
    log = tmp_path / "ros2-tls.log"
    args = [str(pliant_bin()), "ros2", "--ns", s.ns, "--iceoryx2-prefix", s.prefix, "--allow-commands"]
    args += ["--listen", f"tls/localhost:{port}", "--python", sys.executable]
    args += ["--tls-ca", str(c["ca"]), "--tls-cert", str(c["bridge"][0]), "--tls-key", str(c["bridge"][1])]
    with open(log, "wb") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=child_env(), cwd=REPO, start_new_session=True)
    peers = []
    try:
        good = tls_peer(port, c["ca"], c["peer"])
        peers.append(good)
        node = f"/%{s.ns}/pliant_bridge"
        until("the bridge's node over mutual TLS", lambda: any(t.endswith(node) for t in good.tokens()))
        q = list(s.robot.sensors().q_s)
        before = s.robot.status().setpoint_seq
        target = key(s.ns, "target_joint", "sensor_msgs/msg/JointState")
        for who, cert in (("no certificate", None), ("another CA's certificate", c["stranger"])):
            stranger = tls_peer(port, c["ca"], cert)
            peers.append(stranger)
            time.sleep(0.3)
            stranger.put(target, joint_target(q), 50)
            sub = stranger.subscribe(key(s.ns, "joint_states", "sensor_msgs/msg/JointState"))
            time.sleep(0.5)
            assert sub.try_recv() is None, who
            assert s.robot.status().setpoint_seq == before, who
        replies = Replies(good, s.ns)
        good.put(target, joint_target(q), 51)
        assert replies.wait(51)["verdict"] == "accepted"
    finally:
        for p in peers:
            p.close()
        code = stop(proc)
    assert code == 0, log.read_text()
    assert "mutual TLS" in log.read_text()


def test_tls_options_are_checked_before_anything_starts(tmp_path):
    f = tmp_path / "x.pem"
    f.write_text("")
    for args, want in (
        (["--listen", "tls/localhost:7999"], "a tls/ endpoint needs --tls-ca"),
        (["--tls-ca", str(f), "--tls-cert", str(f), "--tls-key", str(f), "--listen", "tcp/127.0.0.1:7999"],
         "accepted tls/ endpoints only"),
    ):
        out = subprocess.run([str(pliant_bin()), "ros2", *args], capture_output=True, text=True, timeout=60, env=child_env())
        assert out.returncode == 2 and want in out.stderr, (args, out.stderr)
