"""
The payload parameters' names, their runtime values and the payload body they give.

``payload.mass`` (kg), ``payload.com`` (m, gripper frame) and ``payload.inertia.<term>``
(kg m^2, about the centre of mass, gripper axes) can change at runtime: :class:`PayloadValues`
applies a change one parameter at a time and :func:`parse_payload` checks the result as the
description's payload is checked. Their declarations (``params.payload_specs``) are in the
parameter table, :mod:`manip_kinematics.ros.params`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from manip_kinematics.errors import DescriptionError
from manip_kinematics.model.description import parse_body, RigidBody
import numpy as np

#: The six independent inertia terms, as ``payload.inertia.<term>`` and the description name them.
INERTIA_TERMS = ('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz')
_TERM_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def inertia_terms(inertia: Any) -> dict[str, float]:
    """Return the :data:`INERTIA_TERMS` of a symmetric ``(3, 3)`` inertia tensor."""
    i = np.asarray(inertia, dtype=float)
    return {term: float(i[index]) for term, index in zip(INERTIA_TERMS, _TERM_INDEX)}


#: The payload parameters' names (``payload_specs`` declares them in this order).
PAYLOAD_MASS = 'payload.mass'
PAYLOAD_COM = 'payload.com'
PAYLOAD_INERTIA_PREFIX = 'payload.inertia.'
PAYLOAD_PARAMETERS = (PAYLOAD_MASS, PAYLOAD_COM) + tuple(
    PAYLOAD_INERTIA_PREFIX + t for t in INERTIA_TERMS
)


@dataclass
class PayloadValues:
    """The payload parameters' current values, updated one parameter at a time."""

    mass: float
    com: list[float]
    inertia: dict[str, float] = field(default_factory=dict)

    def with_changes(self, changes: Mapping[str, Any]) -> PayloadValues:
        """Return a copy with the payload parameters in ``changes`` applied (others ignored)."""
        out = PayloadValues(self.mass, list(self.com), dict(self.inertia))
        for name, value in changes.items():
            if name == PAYLOAD_MASS:
                out.mass = value
            elif name == PAYLOAD_COM:
                out.com = list(value)
            elif (
                name.startswith(PAYLOAD_INERTIA_PREFIX)
                and name[len(PAYLOAD_INERTIA_PREFIX):] in INERTIA_TERMS
            ):
                out.inertia[name[len(PAYLOAD_INERTIA_PREFIX):]] = value
        return out


def parse_payload(values: PayloadValues) -> RigidBody:
    """
    Return the payload body from its parameter values.

    Raises :class:`DescriptionError` naming each bad parameter (negative mass, ``payload.com`` not
    3 numbers, an inertia that is not positive semi-definite or breaks the triangle inequality).
    """
    com: Any = [float(v) for v in values.com]
    data = {
        'mass': float(values.mass),
        'com': com,
        'inertia': {k: float(v) for k, v in values.inertia.items()},
    }
    body = parse_body(data, 'payload')
    return RigidBody(
        body.mass, np.asarray(body.com, dtype=float), np.asarray(body.inertia, dtype=float)
    )


def payload_rejection(error: DescriptionError) -> str:
    """One-line reason for a refused payload change."""
    return 'payload refused, old payload kept: ' + '; '.join(error.problems)
