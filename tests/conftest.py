"""Shared fixtures: the default arm spec and its kinematic limits."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from pathlib import Path

# Offscreen rendering (the video test) needs a headless GL chosen before MuJoCo is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from aerial_tapearm.arm.kinematics import KinematicLimits
from aerial_tapearm.arm.spec import ArmSpec, load_arm_spec


@pytest.fixture(scope="session")
def arm_spec() -> ArmSpec:
    return load_arm_spec()


@pytest.fixture(scope="session")
def limits(arm_spec: ArmSpec) -> KinematicLimits:
    return KinematicLimits.from_spec(arm_spec)


def _children_of(pid: int) -> list[int]:
    """The live child processes of ``pid`` (Linux /proc; empty elsewhere)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _command_of(pid: int) -> str:
    """A process's command line (its first 120 characters), or '?' once it is gone."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()[:120]
    except OSError:
        return "?"


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Close the zenoh sessions and end the child processes (nodes, SITL autopilots, sweeps) a test left, and say so.

    An open session keeps its subscribers' non-daemon callback threads alive, and the interpreter waits
    for them at exit: the run would hang after its summary. Each test closes its own; this is the net
    under a test that failed before its teardown did.
    """
    from aerial_tapearm.bus.session import close_open_sessions

    sessions = close_open_sessions()
    if sessions:
        print(f"\nconftest: closed {sessions} zenoh session(s) a test left open", file=sys.stderr)
    leaked = _children_of(os.getpid())
    what = {pid: _command_of(pid) for pid in leaked}
    for pid in leaked:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + 10.0
    while leaked and time.monotonic() < deadline and set(_children_of(os.getpid())) & set(leaked):
        time.sleep(0.1)
    for pid in set(_children_of(os.getpid())) & set(leaked):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if leaked:
        print(f"\nconftest: ended {len(leaked)} child process(es) a test left running: "
              + "; ".join(f"{pid} ({what[pid]})" for pid in leaked), file=sys.stderr)
