"""A run's record (docs/record.md): what the launcher hears on the network while a scenario
runs, and the metrics computed from it. The recorder reads the sim's truth, which no controller
may."""

from __future__ import annotations

import csv
import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from common.messages import MessageError
from common.topics import TOPICS

log = logging.getLogger(__name__)

OUTCOMES = ("arrived", "collision", "timeout", "target_lost", "error")
RETURN_CELL_M = 0.05  # the record's obstacle returns, one per world cell this wide
RETURN_TOPICS = {"viz_obstacle": "laser", "viz_depth": "depth", "viz_leg_tops": "leg tops"}
# Stage latencies from the propagated stamps: the first arrival of a message stamped t, less
# the arrival of the tick's clock (published with the sensors of tick t).
STAGE_TOPICS = {
    "laser_processing": "spiral_center",
    "detector": "vf",
    "spiral": "spiral_cmd",
    "ibvs": "ibvs_cmd",
}


@dataclass
class Record:
    """Time series, one row per message; times in sim seconds."""

    truth: list[tuple] = field(default_factory=list)  # t, x, y, yaw, pan, v, ω, clearance, n
    contacts: list[tuple[float, list[str]]] = field(default_factory=list)
    status: list[tuple] = field(default_factory=list)  # t, state, controller, d_os, err, guard
    commands: list[tuple[float, float, float]] = field(default_factory=list)  # t, v, ω
    centers: list[tuple[float, float, float]] = field(default_factory=list)  # t, d, θ
    arrived_t: float | None = None
    target_lost_t: float | None = None
    deadline_misses: int = 0
    # wall arrival times (s, monotonic) by stamp (ns)
    clock_wall: dict[int, float] = field(default_factory=dict)
    stage_wall: dict[str, dict[int, float]] = field(default_factory=dict)
    scan_to_cmd_wall: dict[int, float] = field(default_factory=dict)
    image_to_cmd_wall: dict[int, float] = field(default_factory=dict)
    scan_stamps: set[int] = field(default_factory=set)
    image_stamps: set[int] = field(default_factory=set)
    dropped: int = 0
    # obstacle returns seen, by source ("laser": the nearest obstacle's, "depth": the head
    # camera's, "leg tops": the tops laser processing put over legs), as world cells
    # RETURN_CELL_M wide, placed with the truth pose of their time
    returns: dict[str, set[tuple[int, int]]] = field(
        default_factory=lambda: {source: set() for source in RETURN_TOPICS.values()}
    )
    first_truth_wall: float | None = None
    last_truth_wall: float | None = None

    @property
    def stepping_wall_s(self) -> float:
        """Wall time from the first truth to the last: the sim's clock running."""
        if self.first_truth_wall is None or self.last_truth_wall is None:
            return 0.0
        return self.last_truth_wall - self.first_truth_wall

    @property
    def sim_time_s(self) -> float:
        return self.truth[-1][0] if self.truth else 0.0


class Recorder:
    """Subscribes, in the launcher's session, to what a run's record needs.

    ``on_end`` is called (on a Zenoh thread) when a sample may have ended the run: the first
    contact, the arrival, the target lost, and the first truth at or past ``end_s`` (the run's
    time limit). Not on every sample: ~500 come in a sim second, and a watcher woken for each
    kept the launcher's main thread busy (~4 % of a core here). A watcher still polls for
    progress, for a process that died and for a stall."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        on_end: Callable[[], None] | None = None,
        end_s: float = math.inf,
    ) -> None:
        self.record = Record()
        self._lock = threading.Lock()
        self._on_end = on_end or (lambda: None)
        self._end_s = end_s
        handlers = {
            "truth": self._truth,
            "mix_status": self._status,
            "cmd_vel": self._command,
            "clock": self._clock,
            "spiral_center": self._center,
            **{topic: self._returns(source) for topic, source in RETURN_TOPICS.items()},
            **{
                topic: self._stage(stage)
                for stage, topic in STAGE_TOPICS.items()
                if topic != "spiral_center"
            },
        }
        self.record.stage_wall = {stage: {} for stage in STAGE_TOPICS}  # before any sample
        self._subs = [
            session.declare_subscriber(TOPICS[topic].key(namespace), self._wrap(topic, handler))
            for topic, handler in handlers.items()
        ]

    def _wrap(self, topic: str, handler: Callable[[Any, float], None]):
        spec = TOPICS[topic]

        def on_sample(sample: zenoh.Sample) -> None:
            wall = time.monotonic()
            try:
                msg = spec.decode(sample.payload.to_bytes())
            except MessageError as exc:
                with self._lock:
                    self.record.dropped += 1
                log.warning("recorder: dropped a malformed payload: %s", exc)
                return
            with self._lock:
                handler(msg, wall)

        return on_sample

    def _truth(self, msg, wall: float) -> None:
        if self.record.first_truth_wall is None:
            self.record.first_truth_wall = wall
        self.record.last_truth_wall = wall
        x, y, yaw = msg.pose
        v, omega = msg.velocity
        t = msg.header.stamp.s
        first_contact = bool(msg.contacts) and not self.record.contacts
        ending = first_contact or t >= self._end_s > self.record.sim_time_s
        self.record.truth.append(
            (t, x, y, yaw, msg.head_pan, v, omega, msg.clearance_m, len(msg.contacts))
        )
        if msg.contacts:
            self.record.contacts.append((t, list(msg.contacts)))
        self.record.deadline_misses = msg.deadline_misses
        if ending:
            self._on_end()

    def _status(self, msg, wall: float) -> None:
        t = msg.header.stamp.s
        self.record.status.append(
            (t, msg.state, msg.controller, msg.d_os, msg.corner_error_px, msg.guard)
        )
        if msg.arrived and self.record.arrived_t is None:
            self.record.arrived_t = t
            self._on_end()
        if msg.target_lost and self.record.target_lost_t is None:
            self.record.target_lost_t = t
            self._on_end()
        self.record.scan_to_cmd_wall.setdefault(msg.scan_stamp_ns, wall)
        self.record.image_to_cmd_wall.setdefault(msg.image_stamp_ns, wall)

    def _command(self, msg, _wall: float) -> None:
        self.record.commands.append((msg.header.stamp.s, msg.linear.x, msg.angular.z))

    def _clock(self, msg, wall: float) -> None:
        self.record.clock_wall[msg.ns] = wall
        if msg.scan:
            self.record.scan_stamps.add(msg.ns)
        if msg.image:
            self.record.image_stamps.add(msg.ns)

    def _center(self, msg, wall: float) -> None:
        d, theta = msg.data
        self.record.centers.append((msg.header.stamp.s, d, theta))
        self.record.stage_wall["laser_processing"].setdefault(msg.header.stamp.ns, wall)

    def _returns(self, source: str) -> Callable[[Any, float], None]:
        """Points in the base frame (a PointCloud) into world cells, with the latest truth
        pose (in lockstep that of the same tick; in realtime a few ms later: a picture's
        accuracy)."""

        def on_message(msg, _wall: float) -> None:
            if not self.record.truth or len(msg.points) == 0:
                return
            _, x, y, yaw = self.record.truth[-1][:4]
            c, s = math.cos(yaw), math.sin(yaw)
            px, py = msg.points[:, 0], msg.points[:, 1]
            wx, wy = x + c * px - s * py, y + s * px + c * py
            cells = np.floor(np.column_stack([wx, wy]) / RETURN_CELL_M).astype(int)
            self.record.returns[source].update(map(tuple, cells.tolist()))

        return on_message

    def _stage(self, stage: str) -> Callable[[Any, float], None]:
        def on_message(msg, wall: float) -> None:
            self.record.stage_wall[stage].setdefault(msg.header.stamp.ns, wall)

        return on_message

    def snapshot(self) -> dict[str, Any]:
        """The latest truth and status, for progress lines and end conditions."""
        with self._lock:
            r = self.record
            return {
                "t": r.sim_time_s,
                "truth": r.truth[-1] if r.truth else None,
                "status": r.status[-1] if r.status else None,
                "contacts": r.contacts[0] if r.contacts else None,
                "arrived_t": r.arrived_t,
                "target_lost_t": r.target_lost_t,
            }

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def write_trace(path: Path, record: Record) -> None:
    """``trace.csv``: one row per truth tick with the mixer's state at that tick, for a person
    (or a spreadsheet) to look into a run."""
    status_t = np.array([row[0] for row in record.status]) if record.status else np.zeros(0)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "t_s",
                "x_m",
                "y_m",
                "yaw_rad",
                "pan_rad",
                "v_mps",
                "omega_radps",
                "clearance_m",
                "contacts",
                "state",
                "controller",
                "d_os_m",
                "corner_error_px",
                "guard",
            ]
        )
        for row in record.truth:
            i = int(np.searchsorted(status_t, row[0], side="right")) - 1
            status = record.status[i][1:] if i >= 0 else ("", "", "", "", "")
            writer.writerow(
                [
                    *(f"{v:.5g}" if isinstance(v, float) else v for v in row),
                    *(f"{v:.5g}" if isinstance(v, float) else v for v in status),
                ]
            )


# --- metrics ----------------------------------------------------------------------------------


def percentiles(values_ms: list[float]) -> dict[str, float] | None:
    if not values_ms:
        return None
    a = np.asarray(values_ms)
    return {
        "p50": round(float(np.percentile(a, 50)), 3),
        "p99": round(float(np.percentile(a, 99)), 3),
        "max": round(float(a.max()), 3),
        "n": len(values_ms),
    }


def latencies_ms(record: Record) -> dict[str, dict[str, float] | None]:
    """Per stage, {p50, p99, max} (ms) from the propagated stamps."""
    clock = record.clock_wall
    out = {}
    for stage, arrivals in record.stage_wall.items():
        out[stage] = percentiles([(w - clock[s]) * 1e3 for s, w in arrivals.items() if s in clock])
    for name, arrivals, stamps in (
        ("scan_to_cmd", record.scan_to_cmd_wall, record.scan_stamps),
        ("image_to_cmd", record.image_to_cmd_wall, record.image_stamps),
    ):
        out[name] = percentiles(
            [(w - clock[s]) * 1e3 for s, w in arrivals.items() if s in clock and s in stamps]
        )
    return out


def contact_episodes(truth: list[tuple]) -> int:
    """Collisions as episodes: rises of the contact count from 0."""
    in_contact = [row[8] > 0 for row in truth]
    return sum(
        1 for prev, now in zip([False, *in_contact], in_contact, strict=False) if now and not prev
    )


def path_length_m(truth: list[tuple]) -> float:
    if len(truth) < 2:
        return 0.0
    xy = np.array([(row[1], row[2]) for row in truth])
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def spiral_entries(status: list[tuple]) -> list[dict[str, float]]:
    """When, and how far from O_s, the mixer entered the spiral (state 0/3 → 1/2)."""
    entries = []
    previous = 0
    for t, state, _controller, d_os, *_ in status:
        if state in (1, 2) and previous not in (1, 2):
            entries.append(
                {"t_s": round(t, 3), "distance_m": round(d_os, 3) if math.isfinite(d_os) else None}
            )
        previous = state
    return entries


def mode_switches(status: list[tuple]) -> int:
    controllers = [row[2] for row in status if row[2] in ("ibvs", "spiral")]
    return sum(1 for a, b in itertools.pairwise(controllers) if a != b)


def wrap_deg(angle_rad: float) -> float:
    return math.degrees((angle_rad + math.pi) % (2 * math.pi) - math.pi)


def metrics(
    record: Record,
    *,
    scenario: str,
    criterion: str,
    clock: str,
    profile: str,
    outcome: str,
    goal_pose: tuple[float, float, float],
    dropped: dict[str, int],
    wall_s: float,
    rss_mb: dict[str, float] | None = None,
    cpu_s: dict[str, float] | None = None,
    error: str | None = None,
    failed: dict[str, int] | None = None,
) -> dict[str, Any]:
    """``metrics.json``; every key is documented in docs/record.md#metricsjson. An arrived
    run's path, nearest pass and final errors end at its arrival: how many ticks the sim steps
    after it, before the run stops, depends on the wall clock, and a lockstep run's record must
    not. Its contacts count to the end."""
    end_t = record.arrived_t if outcome == "arrived" and record.arrived_t is not None else math.inf
    truth = [row for row in record.truth if row[0] <= end_t]
    status = [row for row in record.status if row[0] <= end_t]
    final_pose_error_m = final_pose_error_deg = None
    if truth:
        _, x, y, yaw, *_ = truth[-1]
        final_pose_error_m = round(math.hypot(x - goal_pose[0], y - goal_pose[1]), 3)
        final_pose_error_deg = round(abs(wrap_deg(yaw - goal_pose[2])), 2)
    clearances = [row[7] for row in truth if math.isfinite(row[7])]
    final_error = status[-1][4] if status else math.nan
    return {
        "scenario": scenario,
        "criterion": criterion,
        "clock": clock,
        "profile": profile,
        "outcome": outcome,
        "error": error,
        "time_to_goal_s": round(record.arrived_t, 3) if outcome == "arrived" else None,
        "sim_time_s": round(record.sim_time_s, 3),
        "wall_time_s": round(wall_s, 2),
        "real_time_factor": round(record.sim_time_s / record.stepping_wall_s, 3)
        if record.stepping_wall_s > 0
        else None,
        "path_length_m": round(path_length_m(truth), 3),
        "min_clearance_m": round(min(clearances), 3) if clearances else None,
        "collisions": contact_episodes(record.truth),
        "contacts": sorted({name for _, names in record.contacts for name in names}),
        "spiral_entries": spiral_entries(status),
        "mode_switches": mode_switches(status),
        "final_corner_error_px": round(final_error, 2) if math.isfinite(final_error) else None,
        "final_pose_error_m": final_pose_error_m,
        "final_pose_error_deg": final_pose_error_deg,
        "deadline_misses": record.deadline_misses,
        "dropped_messages": {**dropped, "recorder": record.dropped},
        "failed_computations": failed or {},
        "latency_ms": latencies_ms(record),
        "rss_mb": rss_mb or {},
        "cpu_s": cpu_s or {},
    }
