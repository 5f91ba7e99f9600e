"""``reactive-nav demo`` (what ``make demo`` runs): the ``armchair`` scene end to end with the
default criterion (distance prediction) in lockstep, every service its own process; it says
where metrics.json and report.png are."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from deploy import run

DEMO_SCENARIO = "armchair"


def main(argv: Sequence[str], command: str = "demo") -> int:
    args = list(argv)
    if "--out" not in args:
        args += ["--out", str(Path("out") / "demo")]
    return run.main(["--scenario", DEMO_SCENARIO, *args], command=command)
