"""
Checking a description's plain data (YAML mappings, lists, numbers, names) key by key.

:class:`Problems` collects every problem with its key path, so that a loader reports them all at
once, and holds the checks each value goes through: numbers finite and within a magnitude
limit, lists of a length, mappings with known keys, names without control characters. The
limits bound a description as ``limits.max_abs_*`` bound a JointState: far beyond any arm, and
small enough that every output of a JointState within its limits stays finite.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import math
from typing import Any
import unicodedata

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import MAX_PROBLEMS, Problem
from manip_kinematics.model.bounded_input import quote
import numpy as np

MAX_ABS_LENGTH = 1e4
"""Largest |coordinate| of a placement, centre of mass or DH length (m)."""
MAX_ABS_ANGLE = 1e4
"""Largest |angle| of an rpy or DH angle (rad)."""
MAX_MASS = 1e6
"""Largest mass of a link or payload (kg)."""
MAX_ABS_INERTIA = 1e9
"""Largest |term| of an inertia tensor (kg m^2)."""
MAX_ABS_GRAVITY = 1e3
"""Largest |component| of gravity (m/s^2)."""
MAX_NAME_LENGTH = 256
"""Longest joint, link or frame name (characters)."""


def key_name(key: Any) -> str:
    """Return a mapping key as a key path shows it (quoted and shortened unless it is a name)."""
    text = quote(key)
    return key if isinstance(key, str) and text == repr(key) else text


class Problems:
    """
    Every problem of a description with its key path, to report them all at once.

    The first :data:`~manip_kinematics.errors.MAX_PROBLEMS` are kept, then how many more.
    """

    def __init__(self) -> None:
        self.items: list[Problem] = []
        self.more = 0

    def add(self, path: str, message: str) -> None:
        if len(self.items) < MAX_PROBLEMS:
            self.items.append(Problem(path, message))
        else:
            self.more += 1

    def found(self) -> list[Problem]:
        """Return the problems, with a last line counting those not listed."""
        return self.items + ([Problem('', f'... and {self.more} more')] if self.more else [])

    def vector(
        self, value: Any, path: str, length: int = 3, limit: float = math.inf, unit: str = ''
    ) -> FloatArray | None:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            self.add(path, f'expected a list of {length} numbers, got {quote(value)}')
            return None
        out = np.empty(length)
        for k, item in enumerate(value):
            number = self.number(item, f'{path}[{k}]', limit, unit)
            if number is None:
                return None
            out[k] = number
        return out

    def number(
        self, value: Any, path: str, limit: float = math.inf, unit: str = ''
    ) -> float | None:
        """``value`` as a float: a finite number with ``|value| <= limit``; else a problem."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.add(path, f'expected a number, got {quote(value)}')
            return None
        try:
            number = float(value)
        except OverflowError:  # an int beyond the float range
            self.add(path, f'expected a finite number, got {quote(value)}')
            return None
        if not math.isfinite(number):
            self.add(path, f'expected a finite number, got {quote(value)}')
            return None
        if abs(number) > limit:
            self.add(
                path, f'{number:g} is absurd: the limit is |value| <= {limit:g} {unit}'.rstrip()
            )
            return None
        return number

    def mapping(self, value: Any, path: str, keys: Sequence[str]) -> Mapping[str, Any] | None:
        if not isinstance(value, Mapping):
            self.add(path, f'expected a mapping, got {quote(value)}')
            return None
        for key in value:
            if key not in keys:
                self.add(
                    f'{path}.{key_name(key)}', f"unknown key (expected one of: {', '.join(keys)})"
                )
        return value

    def name(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or not value:
            self.add(path, f'expected a non-empty string, got {quote(value)}')
            return '?'
        if len(value) > MAX_NAME_LENGTH:
            self.add(path, f'a name of {len(value)} characters; at most {MAX_NAME_LENGTH}')
            return '?'
        if any(unicodedata.category(c) in ('Cc', 'Cs') for c in value):
            self.add(path, f'{quote(value)} contains a control character')
            return '?'
        return value
