"""Publisher taps: a node writes what it publishes on its loop topics into a file of its own.

A recorder in another process is one more DDS reader of every loop topic; each such reader
costs the loop about 30 % in lockstep (docs/benchmarks.md, "Issue 15, sixth pass"). With a
tap, the publisher itself appends each message's bytes, as published, to an MCAP file
(about 4 us a message), and the launcher merges the taps into recording.mcap when the
nodes have exited (``recording.merge_taps``). Nothing is lost on the way: the file holds
every publish, numbered from 0 in the order of the publishes.

A tap file is a plain MCAP file (profile ``ros2``, no compression). Its schemas carry
only the type names: ``merge_taps`` writes the full definitions. Its ``tap`` metadata
record, written on close, gives the count of each topic: a file without one was not
closed (the node was killed) and may lack its last messages.
"""

import threading
import time

from robot_control_py import names
from robot_control_py.params import String

#: The node parameter that turns the tap on (read-only; empty: off).
RECORD_FILE = String(
    names.RECORD_FILE_PARAM, '',
    'MCAP file this node writes each message it publishes on its loop topics into, as '
    'published (the launcher merges these into recording.mcap); empty: off',
    read_only=True)
#: Metadata record of a closed tap: topic -> messages written.
TAP_METADATA = 'tap'


def type_name(msg_type):
    """``pkg/msg/Type`` of a message class (``sensor_msgs.msg.JointState``)."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def wanted(publisher):
    """Is a message for ``publisher`` wanted: a tap writes it, or a subscription is matched?
    DDS delivers a message to the matched subscriptions only, so one that nobody is matched
    to need not be built (the per-period ControllerState and wrench: 15 and 8 us)."""
    return isinstance(publisher, TappedPublisher) or publisher.get_subscription_count() > 0


class PublisherTap:
    """The tap file of one node; thread-safe (the sim publishes from its loop thread).

    Parameters
    ----------
    path : str
        MCAP file to create.

    Attributes
    ----------
    counts : dict
        topic -> messages written.
    """

    def __init__(self, path):
        from mcap.writer import CompressionType, Writer
        self.path = path
        try:
            self._file = open(path, 'wb')
        except OSError as err:
            raise ValueError(f'{names.RECORD_FILE_PARAM} {path!r}: {err.strerror}') from None
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile='ros2', library='robot_control_py.tap')
        self._schemas, self._channels = {}, {}
        self.counts = {}
        self._lock = threading.Lock()
        self.closed = False

    def wrap(self, publisher):
        """A publisher that also writes what it publishes here (:class:`TappedPublisher`)."""
        topic, name = publisher.topic_name, type_name(publisher.msg_type)
        with self._lock:
            if topic not in self._channels:
                if name not in self._schemas:
                    self._schemas[name] = self._writer.register_schema(name, 'ros2msg', b'')
                self._channels[topic] = self._writer.register_channel(
                    topic, 'cdr', self._schemas[name])
                self.counts[topic] = 0
        return TappedPublisher(publisher, self, self._channels[topic])

    def write(self, topic, channel, data):
        """Append one serialized message of ``topic`` (log time: now, ns since the epoch)."""
        now = time.time_ns()
        with self._lock:
            if self.closed:
                return
            seq = self.counts[topic]
            self._writer.add_message(channel, log_time=now, data=data, publish_time=now,
                                     sequence=seq)
            self.counts[topic] = seq + 1

    def close(self):
        """Write the counts and finish the file; later writes are ignored."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.add_metadata(TAP_METADATA, {k: str(v) for k, v in self.counts.items()})
            self._writer.finish()
            self._file.close()


class TappedPublisher:
    """An rclpy publisher whose :meth:`publish` also writes the message to a tap.

    Everything else (``topic_name``, ``get_subscription_count``, ``handle``...) is the
    publisher's own.
    """

    def __init__(self, publisher, tap, channel):
        self.publisher, self._tap, self._channel = publisher, tap, channel
        self._topic = publisher.topic_name

    def publish(self, msg):
        """Publish ``msg`` (a message or its serialized bytes), then write its bytes."""
        self.publisher.publish(msg)
        if not isinstance(msg, (bytes, bytearray)):
            from rclpy.serialization import serialize_message
            msg = serialize_message(msg)
        self._tap.write(self._topic, self._channel, msg)

    def __getattr__(self, name):
        return getattr(self.publisher, name)
