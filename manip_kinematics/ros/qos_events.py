"""
One incompatible-QoS warning per publisher and subscription, instead of rclpy's two handlers.

rclpy gives every publisher and subscription two default event handlers (incompatible QoS,
incompatible type). Each is a waitable that the executor adds to its wait set on every spin:
about 20 % of the node's CPU per input with 16 publishers. The callbacks here keep one handler,
a throttled warning that names the topic and the offending policy.
"""

from __future__ import annotations

import functools

from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.node import Node

#: Least time between two repeats of one warning or error of the node (s).
WARN_THROTTLE_S = 5.0


def qos_warning(node: Node, topic: str, status: QoSRequestedIncompatibleQoSInfo) -> None:
    """Warn (throttled) that ``topic`` met an endpoint of incompatible QoS, naming the policy."""
    node.get_logger().warning(
        f'{topic}: incompatible QoS with a matched endpoint (policy {status.last_policy_kind}, '
        f'{status.total_count} so far)', throttle_duration_sec=WARN_THROTTLE_S)


def publisher_events(node: Node, topic: str) -> PublisherEventCallbacks:
    """Return the event callbacks of a publisher on ``topic``: :func:`qos_warning` only."""
    return PublisherEventCallbacks(incompatible_qos=functools.partial(qos_warning, node, topic),
                                   use_default_callbacks=False)


def subscription_events(node: Node, topic: str) -> SubscriptionEventCallbacks:
    """Return the event callbacks of a subscription on ``topic``: :func:`qos_warning` only."""
    return SubscriptionEventCallbacks(
        incompatible_qos=functools.partial(qos_warning, node, topic),
        use_default_callbacks=False)
