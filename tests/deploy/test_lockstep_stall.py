"""A lockstep run whose pipeline stalls ends, naming the stage (issue 18, item 4): the real sim
against a stand-in mixer (waiting for IBVS) and a stand-in IBVS whose computation fails every
tick; after a bounded number of deadline misses in a row the sim stops with an error naming
IBVS, instead of stepping one tick per deadline for hours."""

from __future__ import annotations

import subprocess
import threading

import zenoh

from common.lockstep import EVERY_TICK, every_tick
from common.node import Node
from deploy.launch import Processes, client_config, service_command
from sim_bridge.scenario import resolve

START_S = 90.0  # the sim's start (imports, MuJoCo, EGL) on a loaded 2-core machine
DEADLINE_S = 0.02  # the sim's lockstep deadline here: the misses come quickly


def stand_in(session: zenoh.Session, namespace: str, name: str, output: str, needs: dict) -> Node:
    node = Node(name, session, namespace, clock_mode="lockstep")
    node.publisher(output)

    def compute() -> None:
        raise RuntimeError(f"{name} broke")

    node.trigger(compute, when=every_tick, needs=needs)
    return node


def test_a_stalled_lockstep_pipeline_ends_the_run_naming_the_stage(
    router, namespace, tmp_path
) -> None:
    processes = Processes(tmp_path / "logs")
    stop = threading.Event()
    with zenoh.open(client_config(router)) as session:
        nodes = [
            stand_in(session, namespace, "mixer", "cmd_vel", {"ibvs_cmd": EVERY_TICK}),
            stand_in(session, namespace, "ibvs", "ibvs_cmd", {}),
        ]
        threads = [threading.Thread(target=n.spin, args=(stop,), daemon=True) for n in nodes]
        for thread in threads:
            thread.start()
        command = service_command(
            "sim",
            router,
            namespace,
            "lockstep",
            "default",
            [f"lockstep_deadline_s={DEADLINE_S}"],
            ["--scenario", str(resolve("empty")), "--await", "mixer", "ibvs"],
        )
        processes.start("sim", command)
        try:
            status = processes.procs["sim"].wait(timeout=START_S)
        except subprocess.TimeoutExpired:
            status = None
        finally:
            processes.stop()
            stop.set()
            for thread in threads:
                thread.join()
            for node in nodes:
                node.close()
    log_tail = processes.log_tail("sim")
    assert status is not None, f"the sim never gave up:\n{log_tail}"
    assert status == 1
    assert "held up by ibvs" in log_tail, log_tail
