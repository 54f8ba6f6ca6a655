"""What the benchmarks share (imported by the scripts beside it): the machine they ran on, where the SITL
builds are, and how a result is printed and written."""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

# The SITL builds beside the checkout (../shared/sitl), used when neither --autopilot-bin, the environment nor PATH names one.
SHARED_SITL = {"px4": Path(__file__).resolve().parents[2] / "shared" / "sitl" / "px4" / "bin" / "px4",
               "ardupilot": Path(__file__).resolve().parents[2] / "shared" / "sitl" / "ardupilot" / "arducopter"}


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), or what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def sitl_binary(name: str) -> str | None:
    """The ``px4`` or ``ardupilot`` SITL binary as the project finds it, else the shared build, else None."""
    from aerial_tapearm.autopilot.base import find_autopilot_binary
    from aerial_tapearm.errors import UserError

    try:
        return str(find_autopilot_binary(name))
    except UserError:
        return str(SHARED_SITL[name]) if SHARED_SITL[name].is_file() else None


def emit(doc: Any, out: str | Path | None, indent: int = 1) -> None:
    """Print a result as JSON, and write it to ``out`` too (its folder made) when given."""
    text = json.dumps(doc, indent=indent)
    if out:  # written first: a reader that closes the printed stream early (| head) does not lose the file
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text + "\n", encoding="utf-8")
    print(text)
