"""The suite's progress line and its default --jobs (issue 12, item 5)."""

from __future__ import annotations

import os

from deploy.suite import default_jobs, progress_line


def test_the_progress_line_counts_outcomes_and_estimates_what_is_left() -> None:
    line = progress_line(3, 20, ["arrived", "collision", "arrived"], elapsed_s=90.0)
    # 30 s a run so far, 17 runs left
    assert line == "[3/20] 2 arrived, 1 collision; 1m30s elapsed, ~8m30s left"


def test_before_any_run_ends_nothing_is_estimated() -> None:
    assert progress_line(0, 100, [], elapsed_s=4.0) == "[0/100] none done; 4s elapsed, ~? left"


def test_jobs_default_to_the_cores_this_process_may_use() -> None:
    assert default_jobs() == len(os.sched_getaffinity(0)) >= 1
