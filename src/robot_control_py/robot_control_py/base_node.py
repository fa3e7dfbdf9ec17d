"""The rclpy Node the loop nodes (sim, controllers, generator) derive from."""

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node

from robot_control_py.tap import PublisherTap, RECORD_FILE


class LoopNode(Node):
    """An rclpy Node whose publishers and subscriptions get no default QoS-event handlers,
    and whose loop publishers can write what they publish to a tap file.

    rclpy gives each publisher and subscription two default event handlers (incompatible
    QoS, incompatible type) that only log a warning; each is a waitable that every spin of
    the executor polls. On a 1 kHz loop they cost about half of a spin here (docs/
    benchmarks.md), and the peer still logs the same mismatch. Pass ``event_callbacks`` to
    ``create_publisher`` / ``create_subscription`` to have handlers anyway.

    ``create_publisher(..., tap=True)`` returns a ``tap.TappedPublisher`` when the node's
    ``record_file`` parameter (``tap.RECORD_FILE``, declared by the node before it creates
    the publisher) names a file; the file is closed by :meth:`destroy_node`.
    """

    _tap = None

    def create_publisher(self, *args, event_callbacks=None, tap=False, **kwargs):
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        pub = super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)
        path = (self.get_parameter(RECORD_FILE.name).value
                if tap and self.has_parameter(RECORD_FILE.name) else '')
        if not path:
            return pub
        if self._tap is None:
            self._tap = PublisherTap(path)
        return self._tap.wrap(pub)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=event_callbacks, **kwargs)

    def destroy_node(self):
        """Close the tap file (if any), then destroy the node."""
        if self._tap is not None:
            self._tap.close()
        return super().destroy_node()
