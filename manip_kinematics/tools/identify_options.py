"""
The options ``identify_payload`` and ``identify_dynamics`` share, defined once.

    BAG -o OUT --description D [--topic T] [--effort-meaning M]
        [--differentiator savgol|central] [--window N] [--order P] [--max-samples N]
        [--kernel auto|numpy|compiled] [--quiet] [--force]

:func:`add_identify_arguments` adds them to a tool's parser; :func:`differentiator_option`
and :func:`protected_inputs` read them back, :func:`kernel_problems` checks a batch path given
to a tool's function. ``--kernel`` is the batch path of the efforts of the model and of the
payload's effort rows: ``auto`` the compiled kernel when it is built
(:func:`~manip_kinematics.compiled.kernel.make_computer`), else numpy's; the tools' reports
say which ran.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from manip_kinematics.compiled.kernel import PREFER_CHOICES
from manip_kinematics.errors import Problem
from manip_kinematics.stream.estimation import OFFLINE_METHODS
from manip_kinematics.tools.external_estimate import add_effort_meaning_argument
from manip_kinematics.tools.process_bag import (
    DEFAULT_METHOD,
    DEFAULT_ORDER,
    DEFAULT_TOPIC,
    DEFAULT_WINDOW,
    Differentiator,
)

__all__ = ['add_identify_arguments', 'differentiator_option', 'kernel_problems',
           'protected_inputs']


def add_identify_arguments(parser: argparse.ArgumentParser, output: str,
                           max_samples: int) -> None:
    """
    Add the shared options (module doc) to ``parser``.

    ``output``: what ``-o`` writes, for its help; ``max_samples``: the tool's default of
    ``--max-samples``.
    """
    parser.add_argument('bag', type=Path, help='input rosbag2 directory')
    parser.add_argument('-o', '--output', type=Path, required=True, help=f'{output} to write')
    parser.add_argument('--description', required=True,
                        help='bundled description name or YAML path')
    parser.add_argument('--topic', default=DEFAULT_TOPIC,
                        help=f'JointState topic (default {DEFAULT_TOPIC})')
    add_effort_meaning_argument(parser)
    parser.add_argument('--differentiator', choices=OFFLINE_METHODS,
                        default=DEFAULT_METHOD,
                        help=f'derivative estimator (default {DEFAULT_METHOD}, as process_bag; '
                             'savgol and central are non-causal, kalman is the causal filter)')
    parser.add_argument('--window', type=int, default=DEFAULT_WINDOW,
                        help=f'savgol window, odd (default {DEFAULT_WINDOW})')
    parser.add_argument('--order', type=int, default=DEFAULT_ORDER,
                        help=f'savgol polynomial order (default {DEFAULT_ORDER})')
    parser.add_argument('--max-samples', type=int, default=max_samples,
                        help=f'refuse bags with more messages than this (default {max_samples})')
    parser.add_argument('--kernel', choices=PREFER_CHOICES, default='auto',
                        help='batch path of the rigid-body efforts and the payload rows: the '
                             'compiled kernel when built (auto), or force one')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar and no report on stdout')
    parser.add_argument('--force', action='store_true', help='replace existing output files')


def differentiator_option(args: argparse.Namespace) -> Differentiator:
    """Return the differentiator the options name."""
    return Differentiator(args.differentiator, args.window, args.order)


def protected_inputs(args: argparse.Namespace) -> list[Path]:
    """Return the inputs no output may replace: the bag, and the description file if any."""
    description = Path(args.description)
    return [args.bag] + ([description] if description.exists() else [])


def kernel_problems(kernel: str) -> list[Problem]:
    """Return the problem of a batch path that is none of ``--kernel``'s choices (or none)."""
    if kernel in PREFER_CHOICES:
        return []
    return [Problem('kernel', f"must be one of {', '.join(PREFER_CHOICES)}, got {kernel!r}")]
