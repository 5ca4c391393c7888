"""examples/python_stream/stream.py, the README's streaming measurement,
against a real-time system (as the README runs it): a 30 Hz stream moves
joint 4 through its 0.4 rad with no goal refused, the same goals sent with
set_joint too. Not lockstep: the script is paced by the system's device
time, which a lockstep system runs some 50 times faster than the wall
clock, faster than a Python loop reads it."""

import json
import subprocess
import sys

from conftest import REPO, child_env

SCRIPT = REPO / "examples" / "python_stream" / "stream.py"


def run(s, *extra):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--ns", s.ns, "--iceoryx2-prefix", s.prefix, "--seconds", "3", *extra],
        capture_output=True,
        text=True,
        timeout=300,
        env=child_env(),
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_the_stream_script_follows_and_reports(start_system):
    s = start_system("pystream", timing="realtime")
    r = run(s, "--rate", "30")
    assert r["mode"] == "stream" and r["goals_refused"] == 0, r
    assert r["goals_sent"] >= 85, r
    # 3 s of the 0.5 Hz cosine: 0 → 0.4 rad → 0 → 0.4.
    assert r["peak_to_peak_rad"] > 0.9 * 0.4, r
    assert len(r["stream_dtau_max_nm"]) == 7 and r["periods_seen"] > 0, r
    r = run(s, "--rate", "30", "--set-joint")
    assert r["mode"] == "set_joint" and r["goals_refused"] == 0, r
    assert r["peak_to_peak_rad"] > 0.9 * 0.4, r


def test_bad_arguments_name_the_value_and_the_range():
    out = subprocess.run([sys.executable, str(SCRIPT), "--rate", "5000"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--rate = 5000.0: accepted 1 ..= 1000 Hz" in out.stderr, out.stderr
