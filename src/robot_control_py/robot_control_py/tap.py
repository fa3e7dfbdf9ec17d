"""Publisher taps: a node writes what it publishes on its loop topics into a file of its own.

A recorder in another process is one more DDS reader of every loop topic; each such reader
costs the loop about 30 % in lockstep (docs/benchmarks.md, "Issue 15, sixth pass"). With a
tap, the publisher itself appends each message's bytes, as published, to an MCAP file
(1-2 us a message), and the launcher merges the taps into recording.mcap when the
nodes have exited (``recording.merge_taps``). Nothing is lost on the way: the file holds
every publish, numbered from 0 in the order of the publishes.

A tap file is a plain MCAP file (profile ``ros2``, no compression, no chunks, no summary:
read it from the start, ``mcap.stream_reader.StreamReader``). Its schemas carry only the
type names: ``merge_taps`` writes the full definitions. Its ``tap`` metadata
record, written on close, gives the count of each topic: a file without one was not
closed (the node was killed) and may lack its last messages.
"""

import struct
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
#: File buffer, bytes (about a second of the sim's messages): what a killed node loses.
BUFFER = 1 << 19
#: The MCAP file magic, at both ends of the file.
MAGIC = b'\x89MCAP0\r\n'
# An MCAP Message record: opcode, record length, then channel id, sequence, log time,
# publish time and the data (the MCAP specification, "Message").
_MESSAGE = struct.Struct('<BQHIQQ')
_OPCODE_MESSAGE = 0x05
_MESSAGE_FIELDS = 2 + 4 + 8 + 8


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

    The records are written here (``mcap.records``), each message as one ``struct`` pack:
    about 2 us a message against 5 for ``mcap.writer.Writer.add_message``.

    Parameters
    ----------
    path : str
        MCAP file to create.

    Raises
    ------
    ValueError
        If the file cannot be created (with the reason).

    Attributes
    ----------
    counts : dict
        topic -> messages written.
    """

    def __init__(self, path):
        from mcap.records import Header
        self.path = path
        try:
            self._file = open(path, 'wb', buffering=BUFFER)
        except OSError as err:
            raise ValueError(f'{names.RECORD_FILE_PARAM} {path!r}: {err.strerror}') from None
        self._file.write(MAGIC)
        self._record(Header(profile='ros2', library='robot_control_py.tap'))
        self._schemas, self._channels = {}, {}
        self.counts = {}
        self._lock = threading.Lock()
        self.closed = False

    def _record(self, record):
        from mcap.data_stream import RecordBuilder
        builder = RecordBuilder()
        record.write(builder)
        self._file.write(builder.end())

    def wrap(self, publisher):
        """A publisher that also writes what it publishes here (:class:`TappedPublisher`)."""
        from mcap.records import Channel, Schema
        topic, name = publisher.topic_name, type_name(publisher.msg_type)
        with self._lock:
            if topic not in self._channels:
                if name not in self._schemas:
                    self._schemas[name] = len(self._schemas) + 1
                    self._record(Schema(id=self._schemas[name], name=name, encoding='ros2msg',
                                        data=b''))
                self._channels[topic] = len(self._channels) + 1
                self._record(Channel(id=self._channels[topic], topic=topic,
                                     message_encoding='cdr', schema_id=self._schemas[name],
                                     metadata={}))
                self.counts[topic] = 0
        return TappedPublisher(publisher, self, self._channels[topic])

    def write(self, topic, channel, data):
        """Append one serialized message of ``topic`` (log time: now, ns since the epoch)."""
        now = time.time_ns()
        with self._lock:
            if self.closed:
                return
            seq = self.counts[topic]
            self._file.write(_MESSAGE.pack(_OPCODE_MESSAGE, _MESSAGE_FIELDS + len(data),
                                           channel, seq, now, now))
            self._file.write(data)
            self.counts[topic] = seq + 1

    def close(self):
        """Write the counts and the end of the file (no summary); later writes are ignored."""
        from mcap.records import DataEnd, Footer, Metadata
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._record(Metadata(name=TAP_METADATA,
                                  metadata={k: str(v) for k, v in self.counts.items()}))
            self._record(DataEnd(data_section_crc=0))
            self._record(Footer(summary_start=0, summary_offset_start=0, summary_crc=0))
            self._file.write(MAGIC)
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
