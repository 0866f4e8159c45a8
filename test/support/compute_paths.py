"""
The node's two compute paths, for tests that run on both.

``compiled`` is the C kernel with its fast path (the default ``auto`` when it is built),
``numpy`` the reference core in Python; a test parametrised over :data:`COMPUTE_PATHS` passes
``compute_path=...`` to the node and checks that the node runs the path it asked for.
"""

from __future__ import annotations

COMPUTE_PATHS = ('compiled', 'numpy')
"""Values of the node's ``compute_path`` parameter that each name one path."""
