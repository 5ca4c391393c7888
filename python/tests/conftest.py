"""Fixtures: lockstep Pliant systems started with the workspace's binaries,
each in its own namespace and iceoryx2 prefix, stopped (SIGINT, then
SIGKILL after a timeout) even when the test fails, and checked to leave
nothing in /dev/shm or /tmp/iceoryx2.

``PLIANT_BIN_DIR`` names the binaries' folder (default: the repository's
``target/debug``); ``.ci/pytest`` builds them first.
"""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, List, Optional

import pytest

import pliant
from pliant import ipc

REPO = Path(__file__).resolve().parents[2]
BIN_DIR = Path(os.environ.get("PLIANT_BIN_DIR", REPO / "target" / "debug"))
PYTHON_LAW = REPO / "examples" / "python_law" / "pd_gravity.py"
#: Longest a system may take until its controller runs (a debug build on a
#: loaded machine; a bound for a hung start, not a timing check).
READY_TIMEOUT = 60.0
#: Longest a system may take to stop after SIGINT.
STOP_TIMEOUT = 30.0

_counter = [0]


def pliant_bin() -> Path:
    p = BIN_DIR / "pliant"
    if not p.is_file():
        pytest.fail(f"{p} not found: build the workspace first (cargo build --workspace) or set PLIANT_BIN_DIR")
    return p


def child_env() -> dict:
    """The environment of started processes: this interpreter's folder
    first on PATH (a ``#!/usr/bin/env python3`` law runs in this venv),
    then the binaries."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), str(BIN_DIR), env.get("PATH", "")])
    env.pop("PLIANT_IOX2_PREFIX", None)
    return env


def leftovers(prefix: str) -> List[str]:
    """Files in /dev/shm and /tmp/iceoryx2 (recursively) named ``prefix*``."""
    out = []
    for root in ("/dev/shm", "/tmp/iceoryx2"):
        for dirpath, dirnames, filenames in os.walk(root):
            for name in dirnames + filenames:
                if name.startswith(prefix):
                    out.append(os.path.join(dirpath, name))
    return out


@dataclass
class System:
    """A running ``pliant up --lockstep`` and a Python client of it."""

    ns: str
    prefix: str
    proc: subprocess.Popen
    robot: pliant.Robot
    log: Path

    def output(self) -> str:
        return self.log.read_text(errors="replace")


def unique(tag: str) -> tuple[str, str]:
    _counter[0] += 1
    ident = f"{os.getpid()}_{_counter[0]}"
    return f"py{ident}_{tag}", f"pp{ident}_"


def wait_running(robot: pliant.Robot, proc: subprocess.Popen, log: Path) -> None:
    end = time.monotonic() + READY_TIMEOUT
    while time.monotonic() < end:
        if proc.poll() is not None:
            pytest.fail(f"pliant up exited with {proc.returncode} before the controller ran:\n{log.read_text()}")
        try:
            if robot.status(timeout=0.5).state == "running":
                return
        except pliant.NoAnswer:
            pass
    pytest.fail(f"the controller did not run within {READY_TIMEOUT} s:\n{log.read_text()}")


def stop(proc: subprocess.Popen) -> Optional[int]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


def wrapper(path: Path, program: Path, extra: List[str]) -> Path:
    """A script that runs ``program`` with its arguments plus ``extra``."""
    path.write_text(f'#!/bin/sh\nexec "{program}" "$@" {" ".join(extra)}\n')
    path.chmod(0o755)
    return path


class Systems:
    """Lockstep (or real-time) systems started for one scope, each in its
    own prefix; :meth:`stop_all` stops them and says what went wrong."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.started: List[System] = []

    def start(
        self,
        tag: str,
        controller_cmd: Optional[Path] = None,
        extra: Optional[List[str]] = None,
        ns: Optional[str] = None,
        timing: str = "lockstep",
    ) -> System:
        tmp_path = self.tmp_path
        unique_ns, prefix = unique(tag)
        ns = ns or unique_ns
        # The workspace's hal and controller with patient timeouts, as
        # tests/src/lib.rs starts them: lockstep results must not depend on
        # the machine's load (a process descheduled for the default 100 ms
        # made the HAL hold a command or count the plant lost).
        hal = wrapper(tmp_path / "hal", BIN_DIR / "hal", ["--lockstep-timeout", "10000", "--device-timeout", "10000"])
        if controller_cmd is None:
            controller_cmd = wrapper(tmp_path / "controller", BIN_DIR / "controller", ["--sensor-timeout", "10000"])
        args = [str(pliant_bin()), "up", f"--{timing}", "--ns", ns, "--iceoryx2-prefix", prefix]
        args += ["--hal-cmd", str(hal), "--controller-cmd", str(controller_cmd)]
        args += extra or []
        log = tmp_path / f"{ns}.log"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                args, stdout=out, stderr=subprocess.STDOUT, env=child_env(), cwd=REPO, start_new_session=True
            )
        robot = pliant.Robot(ns, iceoryx2_prefix=prefix, package=REPO / "robots" / "gen3")
        system = System(ns, prefix, proc, robot, log)
        self.started.append(system)
        wait_running(robot, proc, log)
        return system

    def stop_all(self) -> List[str]:
        failures = []
        for s in reversed(self.started):
            s.robot.close()
            gc.collect()
            code = stop(s.proc)
            if code != 0:
                failures.append(f"pliant up ({s.ns}) exited with {code}:\n{s.output()}")
            ipc.release_prefix(ipc.config(prefix=s.prefix))
            left = leftovers(s.prefix)
            if left:
                failures.append(f"iceoryx2 files left behind by {s.ns}: {left}")
                for f in left:
                    try:
                        os.unlink(f)
                    except OSError:
                        pass
        self.started.clear()
        return failures


@pytest.fixture
def start_system(tmp_path: Path) -> Iterator:
    """``start_system(tag, controller_cmd=None, extra=[], ns=None)`` starts a
    lockstep system (in its own prefix; namespace ``ns`` or a unique one) and returns a :class:`System` once its controller
    runs. Every system is stopped at the end of the test, must exit 0,
    and must leave nothing of its prefix behind."""
    systems = Systems(tmp_path)
    yield systems.start
    failures = systems.stop_all()
    if failures:
        pytest.fail("\n".join(failures))


@pytest.fixture(scope="module")
def module_system(tmp_path_factory) -> Iterator:
    """One real-time system shared by a module's tests (each test must
    leave it running and take the arm where it finds it); stopped and
    checked as :func:`start_system`'s after the module."""
    systems = Systems(tmp_path_factory.mktemp("module-system"))
    yield systems.start("mod", timing="realtime")
    failures = systems.stop_all()
    if failures:
        pytest.fail("\n".join(failures))
