"""
The compiled kernel (an optional C extension) and the fast path built on it.

``kernel`` wraps the extension (every output of one sample, or of N, in one C call; the causal
Savitzky–Golay update) and :func:`make_computer` picks it or the numpy core; ``fast_path`` takes
a steady JointState from its bytes to the output bytes in one C call, on the stream's state.
Without a C compiler the package builds all the same and runs the numpy core.
"""

from manip_kinematics.compiled.kernel import (
    Kernel,
    kernel_available,
    KernelUnavailable,
    make_computer,
)

__all__ = ['Kernel', 'KernelUnavailable', 'kernel_available', 'make_computer']
