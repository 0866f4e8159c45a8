"""One small error class per area, each with a message that names what is wrong."""

from __future__ import annotations

from collections.abc import Sequence


class ManipKinematicsError(Exception):
    """Base of the package's errors."""


class DescriptionError(ManipKinematicsError):
    """A robot description is invalid. ``problems`` lists every problem, each with its key path."""

    def __init__(self, problems: Sequence[str], source: str = "<description>") -> None:
        self.problems = list(problems)
        self.source = source
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid robot description {source}: {len(self.problems)} problem(s)\n{lines}")


class JointStateError(ManipKinematicsError):
    """A JointState sample cannot be used. ``reason`` is a short key used for counting."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")
