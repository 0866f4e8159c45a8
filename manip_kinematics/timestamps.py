"""
Time as integer nanoseconds, as rosbag2 and rosbags carry it end to end.

A ROS stamp ``(sec, nanosec)`` becomes one int64 count of nanoseconds at the door
(:func:`stamp_ns`) and goes back into a stamp only where a message is written (:func:`to_time`).
Floats appear only inside arithmetic that needs them (the estimator's offsets, rates).

>>> stamp_ns(12, 500)
12000000500
>>> to_time(12000000500)
(12, 500)
"""

__all__ = ['NS_PER_S', 'stamp_ns', 'to_time']

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000


def stamp_ns(sec: int, nanosec: int) -> int:
    """Return the integer nanoseconds of a ROS time ``sec + 1e-9 nanosec``."""
    return int(sec) * NS_PER_S + int(nanosec)


def to_time(time_ns: int) -> tuple[int, int]:
    """Return ``(sec, nanosec)`` of a time in integer nanoseconds, ``0 <= nanosec < 1e9``."""
    sec, nanosec = divmod(int(time_ns), NS_PER_S)
    return sec, nanosec
