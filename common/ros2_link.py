"""One end of a ROS 2 robot's topics on Zenoh (common/ros2_wire.py's layouts): publishers that
put a message's CDR with rmw_zenoh's attachment, subscriptions that take CDR back, and, in
rmw_zenoh mode, the liveliness tokens of a node and its endpoints, so that ``ros2 node list``
and ``ros2 topic list`` see it and rmw_zenoh's subscriptions match its publishers.

The gateway is one such end (it subscribes the robot's sensors and publishes its commands); the
sim as a ROS 2 robot is the other.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence

import zenoh

from common import ros2, ros2_wire
from common.messages import Message, MessageError
from common.ros2_wire import Layout, RobotTopic, RosNode

log = logging.getLogger(__name__)

Received = Callable[[RobotTopic, Message], None]
Malformed = Callable[[str, Exception], None]


class RobotLink:
    """A ROS 2 node on ``layout``: ``publishes`` are put with :meth:`put`; each message of
    ``subscribes`` is decoded from CDR and handed to ``received`` (on Zenoh's thread); a sample
    that is not its type's CDR (or, in rmw_zenoh mode, lacks the attachment) goes to
    ``malformed`` with its key, and is dropped. ``ros_names`` remaps a topic's ROS name."""

    def __init__(
        self,
        session: zenoh.Session,
        layout: Layout,
        node_name: str,
        publishes: Sequence[RobotTopic],
        subscribes: Sequence[RobotTopic],
        received: Received,
        malformed: Malformed,
        ros_names: dict[str, str] | None = None,
    ) -> None:
        self.layout = layout
        self._names = ros_names or {}
        self._received = received
        self._malformed = malformed
        self._lock = threading.Lock()
        self._sequence: dict[str, int] = {}
        self.tokens: list[str] = []
        self._declared: list = []
        self._node = RosNode(
            layout.domain_id,
            str(session.info.zid()),
            0,
            node_name,
            distribution=layout.distribution,
        )
        rmw = layout.mode == "rmw_zenoh"
        self._gids: dict[str, bytes] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self.keys: dict[str, str] = {}
        for topic in subscribes:
            key = self._key(topic)
            self._declared.append(session.declare_subscriber(key, self._on_sample(topic, key)))
        for topic in publishes:
            key = self._key(topic)
            self._publishers[topic.name] = session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
            )
            self._sequence[topic.name] = 0
        if rmw:  # the node first, then its endpoints (rmw_zenoh's order), ids after the node's
            entity = 0
            self.tokens.append(self._node.token())
            for kind, topics in (
                (ros2_wire.SUBSCRIPTION, subscribes),
                (ros2_wire.PUBLISHER, publishes),
            ):
                for topic in topics:
                    entity += 1
                    token = self._node.endpoint_token(
                        entity, kind, self._topic(topic), topic.ros_type, topic.qos
                    )
                    self.tokens.append(token)
                    if kind == ros2_wire.PUBLISHER:
                        self._gids[topic.name] = ros2_wire.gid(token)
            self._declared += [session.liveliness().declare_token(t) for t in self.tokens]

    def _topic(self, topic: RobotTopic) -> str:
        return self.layout.topic(topic, self._names.get(topic.name))

    def _key(self, topic: RobotTopic) -> str:
        key = self.layout.key(topic, self._names.get(topic.name))
        self.keys[topic.name] = key
        return key

    def _on_sample(self, topic: RobotTopic, key: str):
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                if self.layout.mode == "rmw_zenoh":
                    if sample.attachment is None:
                        raise ValueError("no attachment (rmw_zenoh drops such a sample)")
                    ros2_wire.parse_attachment(sample.attachment.to_bytes())
                # a header-less type (Twist) comes with none: the receiver stamps it
                message = ros2.deserialize(sample.payload.to_bytes(), topic.message_type)
            except (MessageError, ValueError) as exc:  # bad CDR, or a bad attachment
                self._malformed(key, exc)
                return
            self._received(topic, message)

        return on_sample

    def put(self, name: str, message: Message, source_time_ns: int | None = None) -> None:
        """Publish ``message`` on the robot's topic ``name``; rmw_zenoh's attachment carries
        ``source_time_ns`` (default: the wall clock, as rmw_zenoh's)."""
        data = ros2.serialize(message)
        publisher = self._publishers[name]
        if self.layout.mode != "rmw_zenoh":
            publisher.put(data)
            return
        with self._lock:
            self._sequence[name] += 1
            sequence = self._sequence[name]
        stamp = time.time_ns() if source_time_ns is None else source_time_ns
        publisher.put(data, attachment=ros2_wire.attachment(sequence, stamp, self._gids[name]))

    def close(self) -> None:
        for declared in self._declared:
            declared.undeclare()
        for publisher in self._publishers.values():
            publisher.undeclare()
