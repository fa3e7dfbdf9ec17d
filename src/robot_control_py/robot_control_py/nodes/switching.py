"""Switching: how a controller node takes control from the sim and gives it back.

The protocol, between one controller node and the sim (docs/controllers.md):

1. ``active`` set true: the node checks that exactly one node publishes ``/joint_states``,
   then calls ``names.SRV_ACTIVATE`` (SwitchController: its name, command mode, command
   topic and joint names), asynchronously; if the service is not there yet it retries until
   ``activation_timeout`` (wall clock), then gives up and sets ``active`` back to false.
2. The sim switches atomically: every switch increments its activation counter, and from
   then on it applies only commands on this node's command topic that carry the token of
   the response. It publishes ``names.SIM_STATUS`` (activation counter, active controller,
   sim_id) at once and at least five times a second, then answers. On success the node
   starts commanding (``on_start``: the control cycle hands over from the measured state);
   a refusal or a failed call sets ``active`` back to false with the reason.
3. A status with a newer activation than the node's own decides everything else:
   another controller's name is a takeover (stop, ``active`` false); this node's own name in
   a switch it did not make (a recovery from a protective stop, a sim reset, a direct
   service call) asks it to activate again, which hands over from the measured state with a
   fresh token. Older statuses are ignored (they were in flight before the switch), and a
   switch that lands while a request is under way is decided by the activation counters
   when the answer arrives. A new ``sim_id`` (the sim restarted) stops a commanding node.

Setting ``active`` false on the commanding node releases the sim (it switches to no
controller and holds the arm). ``ActivationClient`` is that state machine; the node feeds it
(``request``, ``release``, ``stop``, ``on_status``, ``tick``) and it calls back ``on_start``
and ``set_active``.
"""

import time

from robot_control_py import names


class ActivationClient:
    """One controller's side of the switching protocol (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The controller node (its name, logger, graph and ``active`` parameter).
    client : rclpy.client.Client
        ``SwitchController`` client of ``names.SRV_ACTIVATE``.
    command_topic : str
        The fully resolved topic the node publishes its commands on.
    joint_names : sequence of str
        The node's joints (the sim refuses another robot's).
    on_start : callable
        ``on_start()``: the sim applies this node's commands from now on.
    set_active : callable
        ``set_active(value)``: set the node's ``active`` parameter.

    Attributes
    ----------
    commanding : bool
        True while the sim applies this node's commands (activation confirmed).
    pending : bool
        An activation request is under way.
    preparing : bool
        The node prepares a request (it waits for its first state): the sim's statuses then
        count as they do while a request is under way (a switch to another controller
        before it is no takeover).
    token : int
        The token of the current activation (every command carries it).
    sim_stopped : bool
        The sim reported a protective stop in its latest status.
    last_refusal : str
        Why the last activation was refused ('' if none was).
    """

    def __init__(self, node, client, command_topic, joint_names, on_start, set_active):
        self.node = node
        self.client = client
        self.command_topic = command_topic
        self.joint_names = list(joint_names)
        self._on_start = on_start
        self._set_active = set_active
        self.commanding = False
        self.pending = False
        self.preparing = False
        self.token = 0
        self.activation = 0             # the sim's counter at our last activation
        self.sim_stopped = False
        self.sim_rate = None            # the sim's state rate, Hz (from its status)
        self.state_rate = None          # the rate the node's gains were checked for, Hz
        self._seen = (0, '')            # newest (activation, controller) of the sim's status
        self._sim_id = ''
        self._deadline = None
        self._timeout = 0.0
        self._future = None
        self._mode = ''
        self._waiting_for_service = False
        self._deactivate_reason = None
        self.last_refusal = ''          # why the last activation was refused
        self._log = node.get_logger()

    @property
    def name(self):
        return self.node.get_name()

    # -- requests ---------------------------------------------------------------------------

    def request(self, mode, timeout):
        """Ask the sim to apply this node's ``mode`` commands (never blocks)."""
        self._deactivate_reason = None      # a new request supersedes a deferred one
        states = self.node.resolve_topic_name(names.JOINT_STATES)
        publishers = self.node.get_publishers_info_by_topic(states)
        if len(publishers) > 1:
            who = ', '.join(sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                                   for i in publishers))
            self._refuse(f'{len(publishers)} publishers on {states} ({who}): two sims on this '
                         'domain? Activate once one is left')
            return
        if self.sim_rate is not None and self.state_rate is not None and \
                self.sim_rate < self.state_rate * (1.0 - 1e-9):
            self._refuse(f'the sim runs at {self.sim_rate:g} Hz but the gains were checked for '
                         f'state_rate {self.state_rate:g} Hz: restart the controller with '
                         f'-p state_rate:={self.sim_rate:g}')
            return
        self.pending = True
        self._mode = mode
        self._timeout = timeout
        self._deadline = time.monotonic() + timeout
        if not self.client.service_is_ready():
            self._waiting_for_service = True
            self._log.info(f'waiting up to {timeout:g} s for {names.SRV_ACTIVATE}')
            return
        self._send()

    def _send(self):
        from robot_interfaces_msgs.srv import SwitchController
        self._waiting_for_service = False
        req = SwitchController.Request(controller=self.name, mode=self._mode,
                                       command_topic=self.command_topic,
                                       joint_names=self.joint_names)
        self._future = self.client.call_async(req)
        self._future.add_done_callback(self._on_response)
        self._log.info(f'asking the sim to activate {req.controller} ({req.mode})')

    def _on_response(self, future):
        if future is not self._future:
            return
        self.pending = False
        self._future = None
        try:
            res = future.result()
        except Exception as exc:  # the service call itself failed
            self._refuse(f'activation call failed: {exc}')
            return
        if res is None or not res.success:
            why = 'no answer' if res is None else res.message
            self._refuse(f'the sim refused the activation: {why}')
            return
        if not self.node.get_parameter('active').value:
            self._log.warning('the sim activated this controller but active was set to false '
                              'meanwhile; not commanding (the sim will hold the robot)')
            return
        seen, other = self._seen
        if seen > res.activation and other != self.name:
            self._log.info(f"'{other or 'none'}' took over before the activation completed")
            self._deactivate_reason = f"'{other or 'none'}' is now active"
            return
        self.commanding = True
        self.token, self.activation = res.token, res.activation
        prev = res.previous_controller or 'none'
        self._log.info(f'active (previous controller: {prev}; activation {res.activation})')
        self._on_start()

    def _refuse(self, why):
        self.last_refusal = why
        self.pending = False
        self._future = None
        self._waiting_for_service = False
        self._log.error(f'{why}; setting active back to false')
        self._deactivate_reason = why

    def release(self):
        """The user set ``active`` false while commanding: the sim holds the arm (``''``)."""
        from robot_interfaces_msgs.srv import SwitchController
        if self.commanding and self.client.service_is_ready():
            self.client.call_async(SwitchController.Request(controller=''))

    def stop(self, why):
        """Stop commanding (``active`` set false, or a takeover)."""
        was = self.commanding
        self.commanding = False
        self.pending = False
        self._future = None
        self._waiting_for_service = False
        if was:
            self._log.info(f'stopped commanding: {why}')

    # -- the sim's status -------------------------------------------------------------------

    def on_status(self, msg):
        """Follow the sim's robot_interfaces_msgs/SimStatus (see the module docstring)."""
        self.sim_stopped = msg.protective_stop
        self.sim_rate = msg.target_rate or None
        if msg.sim_id != self._sim_id:
            restarted = bool(self._sim_id)
            self._sim_id, self._seen = msg.sim_id, (0, '')
            if restarted:
                self.activation = 0
                if self.commanding or self.pending:
                    self.stop('the sim restarted')
                    self._set_active(False)
                    return
        if msg.activation < self._seen[0]:
            return                          # in flight from before a newer switch
        self._seen = (msg.activation, msg.active_controller)
        if self.pending or self.preparing or msg.activation <= self.activation:
            return
        active = self.node.get_parameter('active').value
        if msg.active_controller == self.name:
            # A switch to us that we did not make: activate again (a fresh token, a
            # hand-over from the measured state).
            self.stop(f'the sim switched to this controller again ({msg.message})')
            self.activation = msg.activation
            self._log.info('activating again, from the measured state')
            if active:
                self.request(self._mode or self.node.get_parameter('command_mode').value,
                             self.node.get_parameter('activation_timeout').value)
            else:
                self._set_active(True)
        elif self.commanding or active:
            self.stop(f"'{msg.active_controller or 'none'}' is now active")
            self.activation = msg.activation
            self._set_active(False)

    # -- housekeeping -----------------------------------------------------------------------

    def tick(self):
        """Periodic work: deferred deactivation, service retry, activation time-out."""
        if self._deactivate_reason is not None:
            self._deactivate_reason = None
            if self.node.get_parameter('active').value:
                self._set_active(False)
        if self._waiting_for_service and self.client.service_is_ready():
            self._send()
        if self.pending and time.monotonic() > self._deadline:
            if self._waiting_for_service:
                why = (f'the sim service {names.SRV_ACTIVATE} did not appear within '
                       f'{self._timeout:g} s (is the sim running, on the same ROS_DOMAIN_ID?)')
            else:
                why = f'the sim did not answer the activation within {self._timeout:g} s'
            self._refuse(why)
