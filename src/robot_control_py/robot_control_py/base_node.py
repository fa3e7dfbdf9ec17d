"""The rclpy Node the loop nodes (sim, controllers, generator) derive from."""

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node


class LoopNode(Node):
    """An rclpy Node whose publishers and subscriptions get no default QoS-event handlers.

    rclpy gives each publisher and subscription two default event handlers (incompatible
    QoS, incompatible type) that only log a warning; each is a waitable that every spin of
    the executor polls. On a 1 kHz loop they cost about half of a spin here (docs/
    benchmarks.md), and the peer still logs the same mismatch. Pass ``event_callbacks`` to
    ``create_publisher`` / ``create_subscription`` to have handlers anyway.
    """

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=event_callbacks, **kwargs)
