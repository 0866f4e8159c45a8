"""
rosbag2 input and output through ``rosbags``' public API (optional extra, imported lazily).

The names of :mod:`~manip_kinematics.tools.bag.common` (shared),
:mod:`~manip_kinematics.tools.bag.reader` (JointState topics in chunks) and
:mod:`~manip_kinematics.tools.bag.writer` (output and raw bags), in one place.
"""

from manip_kinematics.timestamps import NS_PER_S, stamp_ns
from manip_kinematics.tools.bag.common import (
    absolute_topic,
    BAG_VERSION,
    BagError,
    DEFAULT_CHUNK,
    DEFAULT_DESCRIPTION,
    first_line,
    INFINITE_NS,
    JointSamples,
    PUBLISHER_DEPTH,
    ReadStats,
    SKIPPED_LISTED,
    SUPPORTED_STORAGE,
    typestore,
)
from manip_kinematics.tools.bag.reader import (
    find_connections,
    JointStateBag,
    open_reader,
    skip_reasons,
)
from manip_kinematics.tools.bag.writer import (
    bag_buffer,
    OutputBagWriter,
    qos_profile,
    RawBagWriter,
    rosbags_message,
)

__all__ = [
    'BAG_VERSION',
    'DEFAULT_CHUNK',
    'DEFAULT_DESCRIPTION',
    'INFINITE_NS',
    'NS_PER_S',
    'PUBLISHER_DEPTH',
    'SUPPORTED_STORAGE',
    'SKIPPED_LISTED',
    'BagError',
    'JointSamples',
    'JointStateBag',
    'OutputBagWriter',
    'RawBagWriter',
    'ReadStats',
    'absolute_topic',
    'bag_buffer',
    'find_connections',
    'first_line',
    'open_reader',
    'qos_profile',
    'skip_reasons',
    'stamp_ns',
    'rosbags_message',
    'typestore',
]
