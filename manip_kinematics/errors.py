"""
The package's errors, under one base class, and the structured problems they carry.

A :class:`Problem` is where (a key path) and what; an error listing problems keeps them as
:class:`Problem` items (``error.items``) and renders them once (``error.problems``, the lines
shown). A caller that knows more context, such as the parameter that named a description file,
puts it in front with :meth:`Problem.within` instead of editing the text.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

#: Most problems listed in one error; the rest are counted ("... and N more").
MAX_PROBLEMS = 20


@dataclass(frozen=True)
class Problem:
    """
    One problem of an input: where it is (a key path) and what is wrong.

    ``path`` is the key path of what is wrong in the input (``joints[0].link.mass``,
    ``payload.com[1]``, ``link 'wrist'``; ``""`` for the input as a whole), and ``message``
    what is wrong. ``context`` names what encloses the input, outermost
    first (the parameter, the file). ``str()`` renders ``context: path: message``.
    """

    path: str
    message: str
    context: tuple[str, ...] = ()

    def __str__(self) -> str:
        return ': '.join((*self.context, *((self.path,) if self.path else ()), self.message))

    def within(self, *outer: str) -> Problem:
        """
        Return this problem seen from ``outer`` (outermost first).

        A name said twice in a row is said only once:
        ``Problem("joints[0].type", m).within("description", "arm.yaml")`` renders
        ``description: arm.yaml: joints[0].type: m``.
        """
        names: list[str] = []
        for name in (*outer, *self.context):
            if name and (not names or names[-1] != name):
                names.append(name)
        if names and names[-1] == self.path:
            names.pop()
        return Problem(self.path, self.message, tuple(names))


def as_problem(problem: Problem | str) -> Problem:
    """``problem`` as a :class:`Problem`; a plain text is a problem of the input as a whole."""
    return problem if isinstance(problem, Problem) else Problem('', problem)


def problem_lines(problems: Sequence[Problem | str], limit: int = MAX_PROBLEMS) -> str:
    """
    ``  - problem`` lines, the first ``limit`` of them, then ``  - ...

    and N more`` (a list of ``limit + 1``, such as a loader's capped list that ends in its own
    count, is shown whole).
    """
    if len(problems) <= limit + 1:
        return '\n'.join(f'  - {p}' for p in problems)
    shown = [f'  - {p}' for p in problems[:limit]]
    shown.append(f'  - ... and {len(problems) - limit} more')
    return '\n'.join(shown)


class ManipKinematicsError(Exception):
    """Base of the package's errors."""


class ProblemsError(ManipKinematicsError):
    """
    An error that lists problems.

    ``items`` holds each as a :class:`Problem`, ``problems`` their rendered lines, as the
    message shows them.
    """

    def __init__(self, problems: Sequence[Problem | str], message: str) -> None:
        self.items = [as_problem(p) for p in problems]
        self.problems = [str(p) for p in self.items]
        super().__init__(message)


class DescriptionError(ProblemsError):
    """
    A robot description is invalid.

    ``items`` lists every problem, each with its key path (the loaders stop listing after
    :data:`MAX_PROBLEMS` and count the rest in a last line).

    ``source`` names the description (a file, ``robot_description``); ``located`` is True when
    the problems lie inside it (a caller naming it puts ``source`` before each) and False when
    they concern the source as a whole and already name it (no such file, too large).
    """

    def __init__(
        self,
        problems: Sequence[Problem | str],
        source: str = '<description>',
        omitted: int = 0,
        located: bool = True,
    ) -> None:
        self.source = source
        self.located = located
        count = len(problems) - (1 if omitted else 0) + omitted  # "... and N more" is not one
        super().__init__(
            problems,
            f'invalid robot description {source}: {count} problem(s)\n{problem_lines(problems)}',
        )

    def named(self, *outer: str) -> list[Problem]:
        """
        Return the problems seen from ``outer``, e.g. the parameter that named the description.

        ``source`` is put in front of those located inside it.
        """
        context = (*outer, self.source) if self.located else outer
        return [problem.within(*context) for problem in self.items]


class JointStateError(ManipKinematicsError):
    """A JointState sample cannot be used. ``reason`` is a short key used for counting."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f'{reason}: {detail}')
