#!/usr/bin/env python3
"""Stream goals to a running Pliant system, as teleoperation or a learned
policy does, and measure how the arm follows: joint 4 along
``q_4(t) = q_4(0) + A (1 - cos(2 pi f t))`` (0 to 2 A and back, starting at
rest), goals sent ``--rate`` times a second of the system's device time for
``--seconds``, through ``robot.stream`` (each goal with the stream's
velocity and ``reach_in = 1 / rate``) or, with ``--set-joint``, through
``robot.set_joint`` (no velocity, waiting for each answer).

Paced by the controller's status clock (device time), so the same command
runs against a real-time system (``pliant up --realtime``: device time is
wall time) and a lockstep one (faster than real time). Prints one JSON
object: goals sent and refused, joint 4's peak to peak (link side, from the
plant's truth: simulation only), the largest and the p99
period-to-period change of every joint's tau_c while streaming and while
holding still before it (Nm, from consecutive status samples), and the
tracking lag (s) and RMS error (rad) of joint 4 at that lag.

    examples/python_stream/stream.py --ns gen3 --rate 30

Exit codes: 0 done, 1 no system or a refused goal.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

import pliant


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ns", default="gen3", help="namespace of the robot's services (default gen3)")
    p.add_argument("--iceoryx2-prefix", default=None, help="iceoryx2 prefix (default $PLIANT_IOX2_PREFIX)")
    p.add_argument("--rate", type=float, default=30.0, help="goals per second of device time, Hz, 1 ..= 1000 (default 30)")
    p.add_argument("--seconds", type=float, default=4.5, help="how long the stream runs, s of device time (default 4.5)")
    p.add_argument("--amplitude", type=float, default=0.2, help="A, rad (default 0.2: 0.4 rad peak to peak)")
    p.add_argument("--frequency", type=float, default=0.5, help="f, Hz (default 0.5)")
    p.add_argument("--joint", type=int, default=4, help="the joint streamed, 1-based (default 4)")
    p.add_argument("--set-joint", action="store_true", help="send each goal with robot.set_joint (no velocity) instead of a stream")
    a = p.parse_args()
    for name, v, ok, accepted in (
        ("--rate", a.rate, 1.0 <= a.rate <= 1000.0, "1 ..= 1000 Hz"),
        ("--seconds", a.seconds, 0.0 < a.seconds <= 600.0, "0 < s <= 600"),
        ("--amplitude", a.amplitude, 0.0 < a.amplitude <= 1.0, "0 < A <= 1 rad"),
        ("--frequency", a.frequency, 0.0 < a.frequency <= 5.0, "0 < f <= 5 Hz"),
    ):
        if not (math.isfinite(v) and ok):
            p.error(f"{name} = {v}: accepted {accepted}")
    return a


def dtau_stats(pairs: list) -> tuple:
    """(max, p99) of |Δτ_c| per joint over consecutive-seq status pairs."""
    if not pairs:
        return [], []
    d = np.abs(np.array(pairs))
    return d.max(axis=0).round(5).tolist(), np.percentile(d, 99, axis=0).round(5).tolist()


def main() -> int:
    a = parse()
    j = a.joint - 1
    try:
        robot = pliant.connect(a.ns, iceoryx2_prefix=a.iceoryx2_prefix)
        start = robot.status(timeout=5.0)
    except pliant.PliantError as e:
        print(f"stream.py: {e}", file=sys.stderr)
        return 1
    if not 0 <= j < len(start.q_n):
        print(f"stream.py: --joint {a.joint}: accepted 1 ..= {len(start.q_n)}", file=sys.stderr)
        return 1
    q0 = start.q_n.copy()
    hold_s = 1.0
    t0 = start.device_time_ns
    sent = 0
    hold, moving = [], []
    trace = []
    prev = None
    last_q = None
    stream = None if a.set_joint else robot.stream(rate_hz=a.rate)
    try:
        for st in robot.iterate("status", timeout=5.0):
            t = (st.device_time_ns - t0) * 1e-9
            if prev is not None and st.seq == prev.seq + 1:
                (hold if t < hold_s else moving).append(st.tau_c - prev.tau_c)
            prev = st
            if t >= hold_s + a.seconds + 1.0:
                break
            ts = t - hold_s
            if 0.0 <= ts <= a.seconds and ts * a.rate >= sent:
                goal = q0.copy()
                tg = sent / a.rate
                goal[j] += a.amplitude * (1.0 - math.cos(2.0 * math.pi * a.frequency * tg))
                if stream is not None:
                    stream.joint(goal)
                else:
                    robot.set_joint(goal)
                sent += 1
            if ts >= 0.0:
                try:
                    last_q = float(robot.truth(timeout=0.0).q[j])
                except pliant.NoAnswer:
                    pass  # no new plant sample since the last: keep the last
                if last_q is not None:
                    trace.append((ts, last_q))
    except pliant.Refused as e:
        print(f"stream.py: goal {sent} refused: {e}", file=sys.stderr)
        return 1
    finally:
        if stream is not None:
            stream.close()
    ts = np.array([t for t, _ in trace])
    qs = np.array([q for _, q in trace])
    signal = lambda t: q0[j] + a.amplitude * (1.0 - np.cos(2.0 * np.pi * a.frequency * np.clip(t, 0.0, None)))
    window = (ts > 1.0) & (ts <= a.seconds)
    lag, rms = 0.0, float("inf")
    for k in range(201):
        s = k * 0.005
        e = float(np.sqrt(np.mean((qs[window] - signal(ts[window] - s)) ** 2))) if window.any() else float("inf")
        if e < rms:
            lag, rms = s, e
    hmax, hp99 = dtau_stats(hold)
    mmax, mp99 = dtau_stats(moving)
    print(
        json.dumps(
            {
                "mode": "set_joint" if a.set_joint else "stream",
                "rate_hz": a.rate,
                "goals_sent": sent,
                "goals_refused": robot.status().setpoints_rejected - start.setpoints_rejected,
                "joint": a.joint,
                "peak_to_peak_rad": round(float(qs.max() - qs.min()), 5) if len(qs) else 0.0,
                "lag_s": round(lag, 3),
                "rms_error_rad": round(rms, 5),
                "hold_dtau_max_nm": hmax,
                "hold_dtau_p99_nm": hp99,
                "stream_dtau_max_nm": mmax,
                "stream_dtau_p99_nm": mp99,
                "periods_seen": len(hold) + len(moving),
            }
        )
    )
    robot.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
