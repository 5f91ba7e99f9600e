"""The docs cannot drift from the code: docs/scenarios.md against the scenario loader's own
schema, docs/record.md against what a run writes, and every docs/ citation against the docs'
headings. Pure: no process, no sim."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

import pytest

from common import scenario_file
from deploy.record import (
    STAGE_TOPICS,
    Record,
    latencies_ms,
    metrics,
    percentiles,
    spiral_entries,
    write_trace,
)
from deploy.suite import summary, with_efficiency
from sim_bridge.scenario import OBSTACLE_TYPES, catalogue, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
SKIP_DIRS = {".git", ".venv", "out", "node_modules", ".pytest_cache", ".ruff_cache"}
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*$")
TICKED = re.compile(r"`([^`]+)`")
# A citation of a docs/ page's heading anywhere (docs/, the page, '#', the anchor), and a
# markdown link to one inside docs/
CITATION = re.compile(r"docs/([A-Za-z0-9_\-]+\.md)#([A-Za-z0-9_\-]+)")
LINK = re.compile(r"\]\(([A-Za-z0-9_\-]+\.md)?#([A-Za-z0-9_\-]+)\)")


# --- reading markdown ---------------------------------------------------------------------------


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation but '-' and '_' dropped, spaces
    to '-'."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _lines_outside_code(text: str) -> list[tuple[str, bool]]:
    """Each line with whether it is inside a fenced code block."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            out.append((line, True))
            continue
        out.append((line, fenced))
    return out


def headings(text: str) -> list[tuple[int, str, int]]:
    """(level, anchor, line index) of every heading outside code blocks."""
    found = []
    for i, (line, fenced) in enumerate(_lines_outside_code(text)):
        m = HEADING.match(line)
        if m and not fenced:
            found.append((len(m.group(1)), slug(m.group(2)), i))
    return found


def anchors(text: str) -> set[str]:
    """Every heading's anchor, with GitHub's -1, -2 ... for repeats."""
    seen: dict[str, int] = {}
    out = set()
    for _, anchor, _ in headings(text):
        n = seen.get(anchor, 0)
        out.add(anchor if n == 0 else f"{anchor}-{n}")
        seen[anchor] = n + 1
    return out


def section(text: str, anchor: str, own: bool = False) -> str:
    """The text under the heading ``anchor``: up to the next heading of its level or above,
    or (``own``) up to the next heading of any level."""
    lines = text.splitlines()
    found = headings(text)
    for k, (level, name, start) in enumerate(found):
        if name != anchor:
            continue
        end = len(lines)
        for next_level, _, index in found[k + 1 :]:
            if own or next_level <= level:
                end = index
                break
        return "\n".join(lines[start + 1 : end])
    raise AssertionError(f"no heading with anchor #{anchor}")


def subsections(text: str, anchor: str) -> list[tuple[str, str]]:
    """(heading text, own text) of each heading one level below ``anchor``'s, inside it."""
    body = section(text, anchor)
    level = next(lv for lv, name, _ in headings(text) if name == anchor)
    lines = body.splitlines()
    out = []
    marks = [(lv, i) for lv, _, i in headings(body) if lv == level + 1]
    for k, (_, start) in enumerate(marks):
        end = marks[k + 1][1] if k + 1 < len(marks) else len(lines)
        out.append((lines[start], "\n".join(lines[start + 1 : end])))
    return out


def tables(text: str) -> list[list[dict[str, str]]]:
    """Every markdown table of ``text`` as rows keyed by the header's cells (lower case)."""
    out: list[list[dict[str, str]]] = []
    header: list[str] | None = None
    for line, fenced in _lines_outside_code(text):
        if fenced or not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = [c.lower() for c in cells]
            out.append([])
        elif not all(set(c) <= set("-: ") for c in cells):
            out[-1].append(dict(zip(header, cells, strict=False)))
    return out


def named(text: str, column: str | None = None) -> dict[str, dict[str, str]]:
    """The rows of every table in ``text`` by each name in backticks in their first cell (or
    in ``column``); fails on a name given twice."""
    rows: dict[str, dict[str, str]] = {}
    for table in tables(text):
        for row in table:
            cell = row.get(column) if column else next(iter(row.values()))
            for name in TICKED.findall(cell or ""):
                assert name not in rows, f"{name!r} documented twice"
                rows[name] = row
    return rows


def read(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


# --- docs/scenarios.md against the loader -------------------------------------------------------

SCENARIOS = "scenarios.md"
TABLE_ANCHORS = {"": "top-level", "robot": "robot", "target": "target"}


def example() -> dict:
    """The TOML block of the page's Example section, parsed."""
    body = section(read(SCENARIOS), "example")
    block = re.search(r"```toml\n(.*?)```", body, re.S)
    assert block, "the Example section has no ```toml block"
    return tomllib.loads(block.group(1))


def accepted_fields(data: dict, monkeypatch: pytest.MonkeyPatch) -> dict[str, set[str]]:
    """Which keys the loader accepts in each table of ``data``, from the loader itself: a
    table's ``finish`` rejects every key it did not read, so what it read is its schema. Keys:
    the table's path ("", "robot", "target"), and "obstacles:TYPE" for each obstacle."""
    finished: list[tuple[str, set[str]]] = []
    original = scenario_file.Table.finish

    def record(table: scenario_file.Table) -> None:
        finished.append((table.path, set(table.read)))
        original(table)

    monkeypatch.setattr(scenario_file.Table, "finish", record)
    parse_scenario(data, "docs/scenarios.md#example")
    monkeypatch.undo()
    out: dict[str, set[str]] = {}
    for path, keys in finished:
        m = re.fullmatch(r"obstacles\[(\d+)\]", path)
        name = f"obstacles:{data['obstacles'][int(m.group(1))]['type']}" if m else path
        assert out.setdefault(name, keys) == keys, f"{name}: the loader reads different keys"
    return out


def field_table(body: str) -> dict[str, dict[str, str]]:
    """The rows of ``body``'s tables that have a ``field`` column, by field name."""
    rows = named(body, "field")
    assert rows, f"no table with a 'field' column in:\n{body[:200]}"
    return rows


def documented_fields() -> dict[str, dict[str, dict[str, str]]]:
    """The page's field tables: by table path as in :func:`accepted_fields`, each field's row."""
    text = read(SCENARIOS)
    out = {
        path: field_table(section(text, anchor, own=True)) for path, anchor in TABLE_ANCHORS.items()
    }
    for title, body in subsections(text, "obstacles"):
        types = TICKED.findall(title)
        assert types, f"obstacle subsection {title!r} names no type in backticks"
        for kind in types:
            assert f"obstacles:{kind}" not in out, f"type {kind!r} documented twice"
            out[f"obstacles:{kind}"] = field_table(body)
    return out


def test_every_obstacle_type_has_a_section_and_is_in_the_example() -> None:
    documented = {k.split(":")[1] for k in documented_fields() if k.startswith("obstacles:")}
    assert documented == set(OBSTACLE_TYPES)
    assert {o["type"] for o in example()["obstacles"]} == set(OBSTACLE_TYPES)


def test_the_docs_name_every_field_the_loader_accepts(monkeypatch: pytest.MonkeyPatch) -> None:
    accepted = accepted_fields(example(), monkeypatch)
    documented = {name: set(rows) for name, rows in documented_fields().items()}
    assert set(accepted) == set(documented)
    for table, fields in accepted.items():
        assert documented[table] == fields, (
            f"{table or 'top level'}: undocumented {sorted(fields - documented[table])}, "
            f"documented but not accepted {sorted(documented[table] - fields)}"
        )


def _without(data: dict, table: str, field: str) -> dict:
    """``data`` with ``field`` removed from ``table`` (for obstacles, from the first of the
    type); an optional field the example leaves out stays out (its loading tests it)."""
    data = copy.deepcopy(data)
    if table.startswith("obstacles:"):
        kind = table.split(":")[1]
        target = next(o for o in data["obstacles"] if o["type"] == kind)
    else:
        target = data[table] if table else data
    target.pop(field, None)
    return data


def test_required_says_what_the_loader_requires() -> None:
    data = example()
    for table, rows in documented_fields().items():
        for field, row in rows.items():
            required = row["required"].strip().lower()
            assert required in ("yes", "no"), f"{table}.{field}: required {required!r}"
            try:
                parse_scenario(_without(data, table, field), "example")
            except scenario_file.ScenarioError as exc:
                assert required == "yes", f"{table}.{field} is documented optional: {exc}"
                assert exc.field.split(".")[-1] == field, exc
            else:
                assert required == "no", f"{table}.{field} is documented required"


def test_an_optional_field_has_its_default_documented() -> None:
    for table, rows in documented_fields().items():
        for field, row in rows.items():
            if row["required"].strip().lower() == "no":
                assert row["default"].strip(), f"{table}.{field}: no default documented"


def test_the_catalogue_lists_every_shipped_scene() -> None:
    listed = named(section(read(SCENARIOS), "catalogue"))
    assert set(listed) == set(catalogue())


# --- docs/record.md against what a run writes ----------------------------------------------------

RECORD = "record.md"


def run_metrics(outcome: str = "timeout") -> dict:
    """The metrics object of an empty record: every key a run writes, whatever happened."""
    return metrics(
        Record(),
        scenario="empty",
        criterion="prediction",
        clock="lockstep",
        profile="default",
        outcome=outcome,
        goal_pose=(0.0, 0.0, 0.0),
        dropped={},
        wall_s=1.0,
    )


def test_every_metrics_key_is_documented() -> None:
    documented = named(section(read(RECORD), "metricsjson", own=True))
    assert set(documented) == set(run_metrics())


def test_every_nested_metrics_key_is_documented() -> None:
    text = read(RECORD)
    entry_keys = spiral_entries([(0.0, 0, "ibvs", 2.0), (1.0, 1, "spiral", 0.8)])[0]
    assert set(named(section(text, "spiral_entries"))) == set(entry_keys)
    stages = set(STAGE_TOPICS) | set(latencies_ms(Record()))
    latency = named(section(text, "latency_ms"))
    assert set(latency) == stages | set(percentiles([1.0]))


def test_every_trace_column_is_documented(tmp_path: Path) -> None:
    path = tmp_path / "trace.csv"
    write_trace(path, Record())
    columns = path.read_text().splitlines()[0].split(",")
    documented = named(section(read(RECORD), "tracecsv"))
    assert list(documented) == columns  # in the file's order


def test_every_suite_key_is_documented() -> None:
    run = run_metrics()
    extra = set(with_efficiency(run, "room_000.toml", {})) - set(run)
    groups = summary([with_efficiency(run, "room_000.toml", {})])
    (group,) = groups.values()
    documented = named(section(read(RECORD), "suitejson"))
    assert set(documented) == extra | set(group)


def test_documented_outcomes_are_the_outcomes() -> None:
    from deploy.record import OUTCOMES

    row = named(section(read(RECORD), "metricsjson", own=True))["outcome"]
    assert set(TICKED.findall(row["meaning"])) == set(OUTCOMES)


# --- docs/design.md against the keys and the mixer ------------------------------------------

DESIGN = "design.md"


def table_with(body: str, first_column: str) -> list[dict[str, str]]:
    """The first table of ``body`` whose first header cell starts with ``first_column``."""
    for table in tables(body):
        if table and next(iter(table[0])).startswith(first_column):
            return table
    raise AssertionError(f"no table whose first column is {first_column!r}")


def test_every_key_is_in_the_design() -> None:
    from common.topics import TOPICS

    body = section(read(DESIGN), "processes-and-keys", own=True)
    rows = table_with(body, "key")
    documented = {name for row in rows for name in TICKED.findall(next(iter(row.values())))}
    assert documented == {topic.suffix for topic in TOPICS.values()}


def test_the_mixer_states_their_labels_and_modes() -> None:
    from common.topics import MIXER_STATES, MODE_IBVS, MODE_SPIRAL
    from services.mixer.model import SPIRAL_STATES

    table = table_with(section(read(DESIGN), "mixer-states"), "state")
    modes = {int(row["state"]): int(row["`mix/mode`"].split()[0]) for row in table}
    assert modes == {s: MODE_SPIRAL if s in SPIRAL_STATES else MODE_IBVS for s in MIXER_STATES}
    labels = {int(row["state"]): TICKED.findall(row["label (`mixer_states`)"]) for row in table}
    assert labels == {s: [name] for s, name in MIXER_STATES.items()}


def test_every_controller_is_named() -> None:
    from deploy.report import CONTROLLER_COLOURS  # every controller the mixer reports

    table = table_with(section(read(DESIGN), "mixer-states"), "controller")
    assert {n for row in table for n in TICKED.findall(row["controller"])} == set(
        CONTROLLER_COLOURS
    )


# --- citations -----------------------------------------------------------------------------------


def _text_files() -> list[Path]:
    files = []
    for path in ROOT.rglob("*"):
        if any(part in SKIP_DIRS for part in path.relative_to(ROOT).parts):
            continue
        if path.suffix in (".py", ".md", ".toml") and path.is_file():
            files.append(path)
    return files


def test_every_docs_citation_names_a_heading() -> None:
    known = {p.name: anchors(p.read_text(encoding="utf-8")) for p in DOCS.glob("*.md")}
    broken = []
    for path in _text_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        cited = [(f, a) for f, a in CITATION.findall(text)]
        if path.parent == DOCS:
            cited += [(f or path.name, a) for f, a in LINK.findall(text)]
        for file, anchor in cited:
            if anchor not in known.get(file, set()):
                broken.append(f"{path.relative_to(ROOT)}: docs/{file}#{anchor}")
    assert not broken, "citations of no heading:\n" + "\n".join(broken)


def test_slug_is_githubs() -> None:
    assert slug("metrics.json") == "metricsjson"
    assert slug("`latency_ms`") == "latency_ms"
    assert slug("`box`, `table`, `chair`") == "box-table-chair"
    assert slug("Arrival and target lost") == "arrival-and-target-lost"
