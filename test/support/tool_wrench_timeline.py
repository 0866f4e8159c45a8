"""
One timeline of JointState samples and tool wrenches, for the node and for process_bag alike.

The same stamps and the same arrival order go to the live node (published one by one) and into
a bag (bag times in that order), so that both must make the same choice for every sample. The
timeline holds wrenches stamped an hour ahead: one alone, and floods of more than the node's
history, before any sample and later. The expected choice is written from the rule alone, over
the genuine wrenches only: sample ``k`` uses the newest genuine wrench that arrived before it
and is stamped at or before it, at most ``MAX_AGE_NS`` older; the wrenches ahead change nothing.

The arm holds still (zero velocity), so a sample's efforts are Pinocchio's gravity efforts with
the chosen wrench, whatever the estimator's warm-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

NS = 1_000_000_000
MS = 1_000_000
HOUR = 3600 * NS
START_NS = 1_700_000_000 * NS
PERIOD_NS = 5 * MS  # 200 Hz
COUNT = 56
MAX_AGE_NS = 100 * MS  # the node's default max_age (0.1 s)
#: More future-stamped wrenches in a flood than the node keeps (32).
FLOOD = 40
#: A still ur5e pose away from singularities.
POSE = (0.3, -1.2, 1.4, -0.8, 1.1, 0.2)


@dataclass(frozen=True)
class Wrench:
    """One tool wrench: its stamp, the frame kind (base, link, gripper) and whether genuine."""

    stamp: int
    frame_kind: str
    genuine: bool


def sample_stamp(k: int) -> int:
    return START_NS + k * PERIOD_NS


def timeline() -> list[tuple[int, list[Wrench]]]:
    """
    Return ``[(k, wrenches that arrive before sample k)]`` for samples ``0 .. COUNT-1``.

    Before sample 0 a flood stamped an hour ahead, then a genuine wrench in the gripper frame;
    before sample 18 one wrench an hour ahead, before sample 19 a genuine one in a link frame;
    before sample 32 a second flood, then a genuine one in the base frame, which goes stale
    after sample 51. (The node publishes from the end of the estimator's warm-up on: sample 14
    with the default window of 15.)
    """
    ahead = [Wrench(sample_stamp(0) + HOUR + j, 'base', False) for j in range(FLOOD)]
    before: dict[int, list[Wrench]] = {
        0: ahead + [Wrench(sample_stamp(0) - 1 * MS, 'gripper', True)],
        18: [Wrench(sample_stamp(18) + HOUR, 'link', False)],
        19: [Wrench(sample_stamp(19) - 1 * MS, 'link', True)],
        32: [Wrench(sample_stamp(32) + HOUR + j, 'gripper', False) for j in range(FLOOD)]
        + [Wrench(sample_stamp(32) - 1 * MS, 'base', True)],
    }
    return [(k, before.get(k, [])) for k in range(COUNT)]


def expected_frame_kinds() -> dict[int, str | None]:
    """Return ``{sample stamp: frame kind of the wrench it uses, or None}`` by the rule."""
    arrived: list[Wrench] = []
    expected: dict[int, str | None] = {}
    for k, wrenches in timeline():
        arrived += [w for w in wrenches if w.genuine]
        t = sample_stamp(k)
        candidates = [w for w in arrived if w.stamp <= t]
        newest = max(candidates, key=lambda w: w.stamp, default=None)
        fresh = newest is not None and t - newest.stamp <= MAX_AGE_NS
        expected[t] = newest.frame_kind if fresh and newest is not None else None
    return expected


def frame_name(robot: Any, kind: str) -> str:
    """Return the robot's frame of a kind: its base, its third link or its gripper."""
    return {'base': robot.base_frame, 'link': robot.link_names[2],
            'gripper': robot.gripper.name}[kind]
