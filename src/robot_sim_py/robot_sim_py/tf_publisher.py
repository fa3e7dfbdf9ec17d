"""The sim's robot_state_publisher: /robot_description, /tf_static and /tf of its robot.

The sim owns the measured state, so it publishes what robot_state_publisher would publish
from its ``/joint_states``, with the same topics, QoS and frame conventions
(docs/sim.md, frames):

* ``names.ROBOT_DESCRIPTION`` (std_msgs/String, reliable, transient local, depth 1): the
  URDF text the sim's Pinocchio and MuJoCo models are built from, once at start-up;
* ``names.TF_STATIC`` (tf2_msgs/TFMessage, reliable, transient local, depth 1): every
  constant transform in one message, once (``description.robot_tree``: fixed joints,
  locked joints, world -> root link, the added frames);
* ``names.TF`` (tf2_msgs/TFMessage, reliable, volatile, depth 100, as tf2_ros'
  TransformBroadcaster): one transform per moving joint, parent link -> child link, from
  the measured joint positions, stamped with the state's sim time, at ``rate`` Hz of sim
  time (the states whose stamps cross the next multiple of ``1 / rate``; 0 = off).

The control loop calls ``update(t_ns, q)`` with every state it publishes; between two due
states that costs one integer comparison. A due state costs the tree's forward pass (plain
floats) and the publish of bytes: the /tf message's frame names never change, so its CDR
serialization is made once and only its stamps and numbers are written into it
(``struct.pack_into`` at offsets found once), about 40 us against 250 us for filling and
publishing the message object here.
"""

import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from robot_control_py import names
from robot_control_py.conversions import set_stamp
from robot_control_py.description import robot_tree
from robot_control_py.model import urdf_text

#: QoS of /robot_description and /tf_static (robot_state_publisher's, tf2_ros' static).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: QoS of /tf (tf2_ros' TransformBroadcaster).
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


def _transform_msg(parent, child, stamp):
    msg = TransformStamped()
    msg.header.frame_id, msg.child_frame_id = parent, child
    msg.header.stamp = stamp
    return msg


def _fill(msg, x, y, z, qx, qy, qz, qw):
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = x, y, z
    r.x, r.y, r.z, r.w = qx, qy, qz, qw


def serialized_layout(msg):
    """The CDR bytes of TFMessage ``msg`` and where each transform's numbers lie in them.

    Each transform gets distinct marker stamps and values, is serialized once, and the
    markers are looked up: per transform the offset of its stamp (``int32 sec, uint32
    nanosec``) and of its seven doubles (translation x y z, rotation x y z w), which are
    contiguous in CDR. ``msg`` is changed (it carries the markers afterwards).

    Returns
    -------
    (bytearray, list of (int, int)) or None
        None unless the encoding is little-endian CDR and every marker was found once.
    """
    for i, t in enumerate(msg.transforms):
        t.header.stamp = Time(sec=0x5A5A0000 + i, nanosec=0x3C3C0000 + i)
        _fill(t, *(1.0e6 + 8 * i + j + 0.5 for j in range(7)))
    data = bytearray(serialize_message(msg))
    if data[:2] != b'\x00\x01':                     # CDR_LE encapsulation
        return None
    offsets = []
    for i, t in enumerate(msg.transforms):
        stamp = struct.pack('<iI', t.header.stamp.sec, t.header.stamp.nanosec)
        values = struct.pack('<7d', *(1.0e6 + 8 * i + j + 0.5 for j in range(7)))
        if data.count(stamp) != 1 or data.count(values) != 1:
            return None
        offsets.append((data.find(stamp), data.find(values)))
    return data, offsets


class RobotStatePublisher:
    """Publishes the robot's description and transforms for a node (see the module doc).

    Parameters
    ----------
    node : rclpy.node.Node
        The sim node (owns the publishers).
    robot : robot_control_py.model.Robot
        The sim's robot; ``update`` takes joint positions in ``robot.joint_names`` order.
    rate : float
        /tf messages per second of sim time; 0 = no /tf.
    stamp_ns : int
        Sim time of the /tf_static transforms, ns.

    Attributes
    ----------
    tree : robot_control_py.description.KinematicTree
    published : int
        /tf messages published so far.
    """

    def __init__(self, node, robot, rate, stamp_ns=0):
        self.tree = robot_tree(robot)
        self.description = urdf_text(robot.name)
        self._description_pub = node.create_publisher(String, names.ROBOT_DESCRIPTION,
                                                      LATCHED)
        self._static_pub = node.create_publisher(TFMessage, names.TF_STATIC, LATCHED)
        self._tf_pub = node.create_publisher(TFMessage, names.TF, TF_QOS)
        self._description_pub.publish(String(data=self.description))
        static = Time()
        set_stamp(static, int(stamp_ns))
        msgs = []
        for t in self.tree.static:
            msgs.append(_transform_msg(t.parent, t.child, static))
            _fill(msgs[-1], *t.translation.tolist(), *t.rotation.tolist())
        self._static_pub.publish(TFMessage(transforms=msgs))
        # One stamp object shared by every transform: the loop sets it once per message.
        self._stamp = Time()
        self._msg = TFMessage(transforms=[
            _transform_msg(parent, child, self._stamp)
            for parent, child in zip(self.tree.parents, self.tree.children)])
        self._layout = serialized_layout(TFMessage(transforms=[
            _transform_msg(parent, child, Time())
            for parent, child in zip(self.tree.parents, self.tree.children)]))
        self.published = 0
        self._period_ns = 0
        self._next_ns = 0
        self.set_rate(rate)

    @property
    def rate(self):
        """/tf messages per second of sim time (0 = off)."""
        return self._rate

    def set_rate(self, rate):
        """Change the /tf rate (Hz of sim time, 0 = off); the next state is published."""
        self._rate = float(rate)
        self._period_ns = int(round(1e9 / self._rate)) if self._rate > 0.0 else 0
        self._next_ns = 0

    def update(self, t_ns, q):
        """Publish /tf for the state at sim time ``t_ns`` (ns) if one is due.

        Parameters
        ----------
        t_ns : int
            The state's stamp, ns of sim time.
        q : array_like, shape (n,)
            Measured joint positions, rad (m), ``robot.joint_names`` order.

        Returns
        -------
        bool
            Whether /tf was published.
        """
        period = self._period_ns
        if not period or (t_ns < self._next_ns and t_ns >= self._next_ns - period):
            return False
        # The next multiple of the period: exactly `rate` messages per second of sim time
        # whatever the state rate (a clock that went back starts again).
        self._next_ns = (t_ns // period + 1) * period
        self._tf_pub.publish(self.tf_message(t_ns, q))
        self.published += 1
        return True

    def tf_message(self, t_ns, q):
        """The /tf message of the state (``t_ns``, ``q``): CDR bytes (or a TFMessage where
        the layout could not be found), what ``update`` publishes."""
        if self._layout is None:
            set_stamp(self._stamp, t_ns)
            for msg, values in zip(self._msg.transforms, self.tree.moving(q)):
                _fill(msg, *values)
            return self._msg
        data, offsets = self._layout
        sec, nanosec = divmod(int(t_ns), 10 ** 9)
        pack = struct.pack_into
        for (at_stamp, at_values), values in zip(offsets, self.tree.moving(q)):
            pack('<iI', data, at_stamp, sec, nanosec)
            pack('<7d', data, at_values, *values)
        return bytes(data)
