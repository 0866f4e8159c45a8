"""
The array types of the package, named once.

Every array of numbers is float64 (:data:`FloatArray`): joint values, frames, wrenches. Shapes
are in each function's docstring: ``(n,)`` per joint, ``(N, ...)`` for N samples.
"""

import numpy as np
import numpy.typing as npt

__all__ = ['FloatArray']

#: A float64 array of any shape.
FloatArray = npt.NDArray[np.float64]
