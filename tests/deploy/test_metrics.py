"""metrics.json from a record: an arrived run's figures end at its arrival."""

from __future__ import annotations

from deploy.record import Record, metrics

GOAL = (1.0, 0.0, 0.0)


def record_moving_on_after_arrival(contact_after: bool) -> Record:
    """A base going along x at 1 m/s, every 10 ms; it arrives at t = 1 s and the sim steps 5
    ticks more (as a run does before the launcher stops it), nearer an obstacle each tick."""
    record = Record()
    for tick in range(106):
        t = tick / 100
        after = t > 1.0
        clearance = 0.1 - 0.01 * (tick - 100) if after else 0.2
        touching = int(contact_after and tick == 105)
        record.truth.append((t, t, 0.0, 0.0, 0.0, 1.0, 0.0, clearance, touching))
        record.status.append((t, 0, "ibvs", 1.0, 1.0 if t <= 1.0 else 9.0, False))
    record.arrived_t = 1.0
    return record


def run_metrics(record: Record) -> dict:
    return metrics(
        record,
        scenario="s",
        criterion="fixed",
        clock="lockstep",
        profile="default",
        outcome="arrived",
        goal_pose=GOAL,
        dropped={},
        wall_s=1.0,
    )


def test_path_clearance_and_final_errors_end_at_the_arrival() -> None:
    result = run_metrics(record_moving_on_after_arrival(contact_after=False))
    assert result["path_length_m"] == 1.0  # not 1.05: the ticks after it are the wall clock's
    assert result["min_clearance_m"] == 0.2
    assert result["final_pose_error_m"] == 0.0
    assert result["final_corner_error_px"] == 1.0
    assert result["collisions"] == 0


def test_a_contact_after_the_arrival_still_counts() -> None:
    assert run_metrics(record_moving_on_after_arrival(contact_after=True))["collisions"] == 1
