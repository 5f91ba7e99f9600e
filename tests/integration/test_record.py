"""``run --record`` and ``replay`` end to end (issue 14, items 2-3): the real pipeline in
lockstep records a bag, opened with the rosbags reader: every channel has its schema, every
message deserialises, each sensor has one message per tick it was sampled at (the clock says
which), and log times are sim times. The controllers replayed on it publish exactly what they
published (0 divergences); with a changed parameter, the first divergence is where the changed
mixer first enters the spiral."""

from __future__ import annotations

import json
import uuid
from collections import Counter
from pathlib import Path

import msgpack
import pytest
from rosbags.rosbag2 import Reader

from common import ros2
from common.messages import Clock
from common.ros2_scene import DERIVED
from deploy.bag import RAW_PREFIX, RUN_CHANNEL, topic_of_channel
from deploy.replay import SETTLE_TICKS, first_divergence, replay
from deploy.run import BAG_DIR, RunConfig, run_scenario
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

CAP_S = 5.0  # past armchair's spiral entry with the fixed criterion (3.5 s)
PERIOD_NS = 10_000_000
# An earlier entry (the default's is at d(O_s) = 0.99 m, by the IBVS safety test)
EARLIER_ENTRY = ["mixer.fixed_enter_m=1.2", "mixer.fixed_exit_m=1.5"]


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    namespace = f"test_{uuid.uuid4().hex[:10]}"
    config = RunConfig(
        "armchair",
        tmp_path_factory.mktemp("record") / "run",
        criterion="fixed",
        namespace=namespace,
        progress=False,
        report=False,
        max_sim_s=CAP_S,
        record=True,
    )
    run_scenario(config)
    assert live_processes(namespace) == []
    return config.out / BAG_DIR


def test_a_recorded_run_is_a_bag_of_every_key(bag: Path) -> None:
    clocks: list[Clock] = []
    stamps: dict[str, list[int]] = {}
    namespaces = set()
    with Reader(bag) as reader:
        assert reader.duration > 0
        for connection, timestamp, data in reader.messages():
            assert connection.msgdef.data, connection.topic  # a schema for each channel
            topic = topic_of_channel(connection.topic)
            if connection.topic == RUN_CHANNEL:
                run = ros2.TYPESTORE.deserialize_cdr(data, connection.msgtype).data
                assert json.loads(run)["scenario_name"] == "armchair"
                continue
            if connection.topic in DERIVED:  # the scene: /tf, /path, /markers
                ros2.TYPESTORE.deserialize_cdr(data, connection.msgtype)
                stamps.setdefault(connection.topic, []).append(timestamp)
                continue
            if topic is None:
                assert connection.topic.startswith(RAW_PREFIX), connection.topic
                key, _ = ros2.payload_from_cdr(data)
                namespaces.add(key.split("/")[0])
                continue
            message = ros2.deserialize(data, topic.type)
            if ros2.conversion(topic.type).has_header:  # else the log time is the stamp
                assert timestamp == ros2.message_stamp(message).ns, connection.topic
            stamps.setdefault(topic.name, []).append(timestamp)
            if isinstance(message, Clock):
                clocks.append(message)
    assert len(namespaces) == 1 and namespaces.pop().startswith("test_")
    # Up to the cap (the launcher stops the sim at an arbitrary point after it):
    cap_ns = round(CAP_S * 1e9)
    ticks = [c for c in clocks if c.clock.ns <= cap_ns]
    assert [c.clock.ns for c in ticks] == [i * PERIOD_NS for i in range(len(ticks))]
    assert len(ticks) == round(CAP_S * 1e9 / PERIOD_NS) + 1
    # The stages' outputs of the last ticks may not have been computed when the sim stopped.
    settled_ns = cap_ns - 100 * PERIOD_NS
    sampled = Counter()
    for c in ticks:
        if c.clock.ns <= settled_ns:
            sampled.update(sensor for sensor in ("scan", "image") if getattr(c, sensor))

    def count(topic: str, until_ns: int = settled_ns) -> int:
        return sum(1 for t in stamps[topic] if t <= until_ns)

    assert count("truth", cap_ns) == count("joint_states", cap_ns) == len(ticks)
    assert count("/tf", cap_ns) == len(ticks)
    assert count("/markers") == count("viz_obstacle")
    assert count("scan") == count("spiral_center") == count("spiral_cmd") == sampled["scan"] > 40
    assert count("image") == count("vf") == count("ibvs_cmd") == sampled["image"] > 80
    assert count("cmd_vel") == count("mix_status") == settled_ns // PERIOD_NS + 1


def test_the_controllers_replayed_publish_what_they_published(bag: Path, tmp_path: Path) -> None:
    recording, replayer = replay(bag, [], None, tmp_path)
    assert replayer.misses == 0
    last = recording.ticks[-1][0]
    until_ns = last.clock.ns - SETTLE_TICKS * last.period_ns
    assert first_divergence(recording.outputs, replayer.outputs, until_ns) is None
    assert sum(len(v) for v in replayer.outputs["cmd_vel"].values()) >= until_ns // PERIOD_NS


def test_a_changed_parameter_diverges_where_the_mixer_now_enters_the_spiral(
    bag: Path, tmp_path: Path
) -> None:
    recording, replayer = replay(bag, EARLIER_ENTRY, None, tmp_path)
    last = recording.ticks[-1][0]
    divergence = first_divergence(
        recording.outputs, replayer.outputs, last.clock.ns - SETTLE_TICKS * last.period_ns
    )
    assert divergence is not None

    def entry_ns(statuses: dict[int, list[bytes]]) -> int:
        return min(t for t, (p, *_) in statuses.items() if msgpack.unpackb(p)["state"] == 1)

    recorded_entry = entry_ns(recording.outputs["mix_status"])
    replayed_entry = entry_ns(replayer.outputs["mix_status"])
    assert replayed_entry < recorded_entry  # the earlier entry...
    assert divergence.stamp_ns == replayed_entry  # ...is where they part, and nothing before
