"""``run --record`` end to end (issue 14, item 2): the real pipeline in lockstep, its bag opened
with the rosbags reader. Every channel has its schema, every message deserialises, each sensor
has one message per tick it was sampled at (the clock says which), and log times are sim
times."""

from __future__ import annotations

from collections import Counter

import pytest
from rosbags.rosbag2 import Reader

from common import ros2
from common.messages import Clock
from deploy.bag import RAW_PREFIX, topic_of_channel
from deploy.run import BAG_DIR, RunConfig, run_scenario
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

CAP_S = 4.0
PERIOD_NS = 10_000_000


def test_a_recorded_run_is_a_bag_of_every_key(tmp_path, namespace) -> None:
    config = RunConfig(
        "armchair",
        tmp_path / "run",
        namespace=namespace,
        progress=False,
        report=False,
        max_sim_s=CAP_S,
        record=True,
    )
    run_scenario(config)
    assert live_processes(namespace) == []
    clocks: list[Clock] = []
    stamps: dict[str, list[int]] = {}
    with Reader(config.out / BAG_DIR) as reader:
        assert reader.duration > 0
        for connection, timestamp, data in reader.messages():
            assert connection.msgdef.data, connection.topic  # a schema for each channel
            topic = topic_of_channel(connection.topic)
            if topic is None:
                assert connection.topic.startswith(RAW_PREFIX), connection.topic
                key, _ = ros2.payload_from_cdr(data)
                assert key.startswith(f"{namespace}/")
                continue
            message = ros2.deserialize(data, topic.type)
            if ros2.conversion(topic.type).has_header:  # else the log time is the stamp
                assert timestamp == ros2.message_stamp(message).ns, connection.topic
            stamps.setdefault(topic.name, []).append(timestamp)
            if isinstance(message, Clock):
                clocks.append(message)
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
    assert count("scan") == count("spiral_center") == count("spiral_cmd") == sampled["scan"] > 40
    assert count("image") == count("vf") == count("ibvs_cmd") == sampled["image"] > 80
    assert count("cmd_vel") == count("mix_status") == settled_ns // PERIOD_NS + 1
