"""A controller node's loop inputs, taken only while it commands or is being activated.

An inactive controller needs nothing of the 1 kHz stream: its hand-over starts from the
latest measured state and the reference offered just before it. So the node subscribes to
``/joint_states``, the references (``/joint_reference``, ``/task_reference``) and the
measured wrench only when it is asked to activate, asks the sim for the switch once the first
state has arrived (or after ``STATE_WAIT`` s without one: a paused or lockstep sim publishes
no new state before a controller answers; the first state that comes is then answered), and
drops the subscriptions once it no longer commands. With five controllers on one sim, the
four inactive ones then cost the machine nothing per period (each took and converted every
state, reference and wrench before, about 0.15 of a core here), and the sim's and the
generator's publishers have fewer readers to serve.
"""

import math
import time

from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from robot_control_py import names
from robot_interfaces_msgs.msg import ReferenceStream, TaskReference as TaskReferenceMsg

#: s (wall clock) the activation waits for a first state before it asks the sim anyway.
STATE_WAIT = 0.1
#: History of the reference subscriptions: in lockstep the generator publishes its set-points
#: up to 0.2 s ahead in bursts (about 50 at 500 Hz).
REFERENCE_DEPTH = 256


class LoopInputs:
    """The loop subscriptions of one controller node (see the module docstring).

    Parameters
    ----------
    node : ControllerNode
        The node: its ``_on_joint_state`` (bytes and stamp), ``_on_joint_reference``
        (bytes), ``_on_task_reference`` and ``_on_wrench`` take the messages (``states``
        reads the stamp of the bytes), ``_ask_sim`` asks the sim for the switch;
        ``_state_msg`` (the latest state) and ``sync`` are cleared when the inputs close.

    Attributes
    ----------
    waiting : bool
        An activation waits for the first state before it asks the sim.
    """

    def __init__(self, node):
        self.node = node
        self._subs = []
        self._generation = 0
        self._waiting = False
        self._since = 0.0
        # The generator's stream (latched, a few messages a run): always taken.
        node.create_subscription(ReferenceStream, names.TRAJECTORY_STREAM, self._on_stream,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_stream(self, msg):
        """The generator started or stopped streaming: the sync waits only while it does."""
        self.released(self.node.sync.stream(msg.first, math.inf if msg.streaming else msg.last))

    def wrench_in_step(self):
        """Does the node that publishes the states also publish the wrench this node takes
        (the sim: one per state, with its stamp)? Then, in lockstep, each state waits for its
        own wrench; a wrench from elsewhere (remapped) is not waited for."""
        node = self.node
        if not node.USES_WRENCH:
            return False

        def writers(topic):
            return {(i.node_namespace, i.node_name) for i in
                    node.get_publishers_info_by_topic(node.resolve_topic_name(topic))}
        return bool(writers(names.WRENCH) & writers(names.JOINT_STATES))

    def answer(self, msg, t=None):
        """Run the node's cycle on state ``msg`` (stamped ``t`` s; read when None) now, or
        once the inputs it waits for have come (``node.sync``, lockstep)."""
        node = self.node
        if not node.sync.hold_back(msg, node.states.stamp(msg) if t is None else t):
            node._control(msg)

    def released(self, state):
        """Answer a state the sync released, if it is still the newest one."""
        node = self.node
        if state is not None and node.commanding and state is node._state_msg:
            node._control(state)

    @property
    def waiting(self):
        """An activation waits for the first state before it asks the sim (to the switching
        protocol this counts as a request under way: ``ActivationClient.preparing``)."""
        return self._waiting

    @waiting.setter
    def waiting(self, value):
        self._waiting = bool(value)
        self.node.switching.preparing = self._waiting

    @property
    def subscribed(self):
        """True while the loop subscriptions exist."""
        return bool(self._subs)

    def activate(self):
        """Subscribe; ask the sim at once if a state is there, else once one comes."""
        self._open()
        self.waiting, self._since = True, time.monotonic()
        if self.node._state_msg is not None:
            self._ask()

    def state_arrived(self):
        """A state came (the node keeps it): a waiting activation asks the sim now."""
        if self.waiting:
            self._ask()

    def tick(self):
        """Housekeeping: ask after ``STATE_WAIT`` without a state; close when not needed."""
        node = self.node
        if self.waiting and time.monotonic() - self._since >= STATE_WAIT:
            self._ask()                 # a paused or lockstep sim waits for us first
        if self._subs and not (self.waiting or node.commanding or node.switching.pending):
            self._close()

    def _ask(self):
        self.waiting = False
        self.node._ask_sim()

    def _open(self):
        if self._subs:
            return
        node, sub = self.node, self._subscribe
        # Depth 1: after a stall the node answers the newest state, never a backlog of old
        # ones (a command computed from a stale state is worse than none). Bytes: the node
        # reads them (``node.states``, serialized.JointStateReader), and the joint
        # references (``node.joint_references``, serialized.JointTrajectoryReader).
        subs = [sub(JointState, names.JOINT_STATES, self._on_state, 1, raw=True),
                sub(JointTrajectory, names.JOINT_REFERENCE, node._on_joint_reference,
                    REFERENCE_DEPTH, raw=True)]
        if node.REFERENCE == 'task':
            subs.append(sub(TaskReferenceMsg, names.TASK_REFERENCE, node._on_task_reference,
                            REFERENCE_DEPTH))
        if node.USES_WRENCH:
            subs.append(sub(WrenchStamped, names.WRENCH, node._on_wrench, 10))
        self._subs = subs

    def _on_state(self, data):
        """/joint_states bytes: to the node with their stamp, or rejected (too short)."""
        try:
            t = self.node.states.stamp(data)
        except ValueError as exc:
            self.node._reject('joint_states', str(exc))
            return
        self.node._on_joint_state(data, t)

    def _subscribe(self, msg_type, topic, callback, depth, raw=False):
        """A subscription whose callback ignores what a destroyed one still delivers (the
        EventsExecutor runs a callback queued before ``destroy_subscription``)."""
        generation = self._generation

        def take(msg):
            if self._generation == generation:
                callback(msg)
        return self.node.create_subscription(msg_type, topic, take, depth, raw=raw)

    def _close(self):
        """Drop the subscriptions and the state kept: a later activation starts afresh."""
        node = self.node
        for sub in self._subs:
            node.destroy_subscription(sub)
        self._subs = []
        self._generation += 1
        node._state_msg = None
        node.cycle.t_state = None       # the time of the next state or reference
        node.sync.forget()
