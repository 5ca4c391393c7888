"""``pliant remote``: a robot on another host, seen through the local
iceoryx2 (``python -m pliant.ros2.remote``; ``pliant remote`` starts it).
It mirrors the namespace's services from the robot host's ``pliant ros2
--relay`` over Zenoh, under a node ``remote@<ns>`` that ``pliant status``
lists, and sends the local tools' setpoints, wrenches and configuration
requests back."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from typing import List, Optional

from .. import ipc
from . import bridge, relay


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="pliant remote", description="Mirror a robot host's Pliant services here over Zenoh.")
    p.add_argument("--ns", required=True, help="the robot namespace")
    p.add_argument("--connect", action="append", default=[], help="the robot host's bridge endpoint, e.g. tcp/10.0.0.2:7448")
    p.add_argument("--listen", action="append", default=[], help="a Zenoh endpoint to listen on")
    p.add_argument("--iceoryx2-prefix", default=None)
    p.add_argument("--iceoryx2-config", default=None)
    p.add_argument("--auth-user", default=None)
    p.add_argument("--auth-password-file", default=None)
    p.add_argument("--duration", type=float, default=None)
    bridge.add_tls_args(p)
    return p.parse_args(argv)


def main(argv: Optional[List[str]] = None) -> int:
    import zenoh

    args = parse_args(argv)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    scheme = "tls" if args.tls_ca else "tcp"
    conf.insert_json5("listen/endpoints", json.dumps(args.listen or [f"{scheme}/127.0.0.1:0"]))
    if args.auth_user:
        try:
            with open(args.auth_password_file, encoding="utf-8") as f:
                password = f.readline().rstrip("\r\n")
        except (OSError, TypeError) as e:
            relay.log(f"--auth-password-file {args.auth_password_file}: {e}")
            return 2
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(args.auth_user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    bridge.tls_config(conf, args)
    stop = [False]
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__(0, True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    cfg = ipc.config(args.iceoryx2_config, args.iceoryx2_prefix)
    session = zenoh.open(conf)
    node = ipc.open_node(f"remote@{args.ns}", cfg)
    side = relay.RemoteSide(session, node, args.ns)
    relay.log(f"mirroring robot '{args.ns}' from {', '.join(args.connect)} into this host's iceoryx2")
    end = math.inf if args.duration is None else time.monotonic() + args.duration
    try:
        while not stop[0] and time.monotonic() < end:
            side.poll()
            time.sleep(0.0005)
    finally:
        relay.log("stopped: " + json.dumps(side.counters))
        side.close()
        session.close()
        del node
    return 0


if __name__ == "__main__":
    sys.exit(main())
