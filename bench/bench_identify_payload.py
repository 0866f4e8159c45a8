"""
CPU time of ``identify_payload`` on the compiled kernel's batch path against numpy's, interleaved.

The recording is the exciting motion of the tests and of ``bench/identification_accuracy.py``
(the bundled ur5e with the test payload ``TOOL``, two sines per joint, Pinocchio's efforts plus
0.01 N m noise, a rosbag2 file written by rosbags): ``--seconds`` (default 60, the longest
motion of identification_accuracy) at ``--rate-hz`` (default 100, the tests' rate). Each round
runs ``identify(bag, fit=all, kernel=...)`` once per path, the paths alternating, and times it
with ``time.process_time`` (the whole tool: reading, differentiation, effort rows, normal
equations, fit). Prints the median CPU seconds of each path, samples per CPU-second and the
ratio numpy / compiled, and checks the two fits agree (the tests' tolerance).

    python bench/bench_identify_payload.py [--rounds 5] [--seconds 60] [--rate-hz 100]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from manip_kinematics.compiled.kernel import kernel_available  # noqa: E402
from manip_kinematics.method.identification import Fit  # noqa: E402
from manip_kinematics.model.description import load_description  # noqa: E402
from manip_kinematics.tools.identify_payload import identify  # noqa: E402
import numpy as np  # noqa: E402
from support.payload_recordings import (  # noqa: E402
    pinocchio_efforts,
    sine_motion,
    TOOL,
    write_effort_bag,
)

PATHS = ('numpy', 'compiled')
AGREEMENT = 1e-11
"""The mass and the COM of the two paths, relative (test/tools/test_identify_payload.py)."""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate-hz', type=float, default=100.0)
    args = parser.parse_args()
    if not kernel_available():
        print('the compiled kernel is not built: nothing to compare', file=sys.stderr)
        return 1
    robot = load_description('ur5e')
    stamps, q, qd, qdd = sine_motion(robot, seconds=args.seconds, rate_hz=args.rate_hz, seed=52,
                                     amplitude=1.6, frequency=0.5)
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=0.01, seed=53)
    times: dict[str, list[float]] = {path: [] for path in PATHS}
    with tempfile.TemporaryDirectory() as folder:
        bag = write_effort_bag(Path(folder) / 'motion', robot, stamps, q, effort, qd)
        fits = {}
        for path in PATHS:  # a warm-up round, untimed (imports, first allocations)
            fits[path] = identify(bag, description='ur5e', fit=Fit.ALL, progress=False,
                                  kernel=path).fit
        for _ in range(args.rounds):
            for path in PATHS:
                begin = time.process_time()
                identify(bag, description='ur5e', fit=Fit.ALL, progress=False, kernel=path)
                times[path].append(time.process_time() - begin)
    numpy_fit, compiled_fit = fits['numpy'], fits['compiled']
    assert numpy_fit.payload is not None and compiled_fit.payload is not None
    mass = abs(compiled_fit.payload.mass / numpy_fit.payload.mass - 1.0)
    com = np.abs(compiled_fit.payload.com - numpy_fit.payload.com).max() / np.linalg.norm(
        numpy_fit.payload.com)
    median = {path: statistics.median(values) for path, values in times.items()}
    samples = len(stamps)
    print(f'identify_payload --fit all, {samples} samples ({args.seconds:g} s at '
          f'{args.rate_hz:g} Hz), median of {args.rounds} interleaved rounds, CPU time:')
    print('| batch path | CPU s | samples / CPU-s |')
    print('|---|---|---|')
    for path in PATHS:
        print(f'| {path} | {median[path]:.3f} | {samples / median[path]:,.0f} |')
    print(f"ratio numpy / compiled: {median['numpy'] / median['compiled']:.2f} x")
    print(f'the two fits: mass {mass:.1e}, COM {com:.1e} relative apart (tests hold them to '
          f'{AGREEMENT:g})')
    return 0 if max(mass, com) < AGREEMENT else 1


if __name__ == '__main__':
    sys.exit(main())
