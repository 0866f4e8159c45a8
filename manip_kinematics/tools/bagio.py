"""rosbag2 input and output through ``rosbags``' public API (optional extra, imported lazily).

The names of :mod:`~manip_kinematics.tools.bag_common` (shared),
:mod:`~manip_kinematics.tools.bag_reader` (JointState topics in chunks) and
:mod:`~manip_kinematics.tools.bag_writer` (output and raw bags), in one place.
"""

from manip_kinematics.tools.bag_common import (
    BAG_VERSION,
    DEFAULT_CHUNK,
    DEFAULT_DESCRIPTION,
    INFINITE_NS,
    NS_PER_S,
    PUBLISHER_DEPTH,
    SKIPPED_LISTED,
    SUPPORTED_STORAGE,
    BagError,
    JointSamples,
    ReadStats,
    absolute_topic,
    first_line,
    stamp_ns,
    typestore,
)
from manip_kinematics.tools.bag_reader import (
    JointStateBag,
    find_connections,
    open_reader,
    skip_reasons,
)
from manip_kinematics.tools.bag_writer import (
    OutputBagWriter,
    RawBagWriter,
    bag_buffer,
    qos_profile,
    rosbags_message,
)

__all__ = [
    "BAG_VERSION",
    "DEFAULT_CHUNK",
    "DEFAULT_DESCRIPTION",
    "INFINITE_NS",
    "NS_PER_S",
    "PUBLISHER_DEPTH",
    "SUPPORTED_STORAGE",
    "SKIPPED_LISTED",
    "BagError",
    "JointSamples",
    "JointStateBag",
    "OutputBagWriter",
    "RawBagWriter",
    "ReadStats",
    "absolute_topic",
    "bag_buffer",
    "find_connections",
    "first_line",
    "open_reader",
    "qos_profile",
    "skip_reasons",
    "stamp_ns",
    "rosbags_message",
    "typestore",
]
