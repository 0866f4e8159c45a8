"""One small error class per area, each with a message that names what is wrong."""

from __future__ import annotations

from collections.abc import Sequence


#: Most problems listed in one error; the rest are counted ("... and N more").
MAX_PROBLEMS = 20


def problem_lines(problems: Sequence[str], limit: int = MAX_PROBLEMS) -> str:
    """``  - problem`` lines, the first ``limit`` of them, then ``  - ... and N more`` (a list of
    ``limit + 1``, such as a loader's capped list that ends in its own count, is shown whole)."""
    if len(problems) <= limit + 1:
        return "\n".join(f"  - {p}" for p in problems)
    shown = [f"  - {p}" for p in problems[:limit]]
    shown.append(f"  - ... and {len(problems) - limit} more")
    return "\n".join(shown)


class ManipKinematicsError(Exception):
    """Base of the package's errors."""


class DescriptionError(ManipKinematicsError):
    """A robot description is invalid. ``problems`` lists every problem, each with its key path
    (the loaders stop listing after :data:`MAX_PROBLEMS` and count the rest in a last line)."""

    def __init__(
        self, problems: Sequence[str], source: str = "<description>", omitted: int = 0
    ) -> None:
        self.problems = list(problems)
        self.source = source
        count = len(self.problems) - (1 if omitted else 0) + omitted  # "... and N more" is not one
        super().__init__(
            f"invalid robot description {source}: {count} problem(s)\n{problem_lines(self.problems)}"
        )


class JointStateError(ManipKinematicsError):
    """A JointState sample cannot be used. ``reason`` is a short key used for counting."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")
