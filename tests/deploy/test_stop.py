"""A normal stop of a service, as the launchers stop it (``Processes.stop``; supervisord with the
same signal), leaves no traceback in its log: neither once it runs nor while it is still
starting (importing MuJoCo, before its own handlers are in place). The sim alone, on the empty
scene, in realtime (it needs nobody else to start its clock)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from deploy.launch import SERVICE_ENTRY, Processes

LINE_TIMEOUT_S = 60.0  # Python, MuJoCo and EGL start on a loaded 2-core machine
POLL_S = 0.01
STARTED_IMPORT = "| common.node"  # -X importtime: the runtime is in, the sim's modules are not


def sim_command() -> list[str]:
    return [
        *SERVICE_ENTRY,
        "sim",
        "--scenario",
        "empty",
        "--clock",
        "realtime",
        "--listen",
        "tcp/127.0.0.1:0",
    ]


def wait_for_line(path: Path, text: str, timeout_s: float) -> None:
    """Until the log at ``path`` holds ``text``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(POLL_S)
    raise AssertionError(f"no {text!r} in {path} within {timeout_s} s")


@pytest.mark.parametrize(
    ("when", "env"),
    [
        ("clock starts", {}),  # running
        (STARTED_IMPORT, {"PYTHONPROFILEIMPORTTIME": "1"}),  # still importing
    ],
    ids=["running", "starting"],
)
def test_a_stopped_sim_leaves_no_traceback(tmp_path: Path, when: str, env: dict[str, str]) -> None:
    processes = Processes(tmp_path)
    log = tmp_path / "sim.log"
    try:
        processes.start("sim", sim_command(), env=env)
        wait_for_line(log, when, LINE_TIMEOUT_S)
    finally:
        processes.stop()
    text = log.read_text(errors="replace")
    assert "Traceback" not in text, text
    assert "KeyboardInterrupt" not in text, text
    if when == "clock starts":
        assert processes.procs["sim"].returncode == 0, text
