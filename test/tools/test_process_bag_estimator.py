"""
``process_bag --differentiator kalman`` (issue 21, item 6): the Kalman filter offline.

On a small bag of noisy positions its efforts match Pinocchio's ``rnea`` at the true motion
within the error the filter's covariance gives; chunked processing equals the whole series; the
command line accepts it.

Reference: the motion written out here, Pinocchio's ``rnea`` and its derivatives on the arm built
from the description by Pinocchio alone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

rosbags = pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from manip_kinematics.model.description import load_description  # noqa: E402, I100
from manip_kinematics.stream.estimation import (  # noqa: E402
    CausalKalman,
    KALMAN_HALO,
    OFFLINE_MEASUREMENT_NOISE,
    OFFLINE_PROCESS_NOISE,
)
from manip_kinematics.tools.process_bag import Differentiator, main, process_bag  # noqa: E402
import pinocchio as pin  # noqa: E402
from support.joint_state_bags import NS, START_NS, write_joint_state_bag  # noqa: E402
from support.reference_pinocchio import build  # noqa: E402

RATE_HZ = 500.0
SAMPLES = 400
ROBOT = 'angular_3dof'
#: Kalman order offline = --order (3, the default): the node's for positions (estimator.order + 1).
ORDER = 3
#: The motion: q_i = AMPLITUDE sin(2 pi FREQUENCY t + PHASES_i), snap at most 3.0 rad/s^4: what
#: the default process noise allows, so the estimate is unbiased to well below its noise.
AMPLITUDE = 0.5  # rad
FREQUENCY = 0.25  # Hz
PHASES = np.array([0.0, 1.0, 2.0])
#: Samples skipped before comparing: the filter's covariance settles from its exact start.
SETTLE = 150
#: An effort error of this many standard deviations (the covariance carried through
#: d tau/d(q, qd, qdd)) fails: 5 sigma, once in ~1.7 million draws of a Gaussian.
ERROR_SIGMAS = 5.0
#: Chunked against whole: the filter restarted KALMAN_HALO samples back has forgotten its start.
CHUNK_TOLERANCE = 1e-9
#: A recording long enough that later chunks start filtering KALMAN_HALO samples back, not at 0.
LONG_SAMPLES = 2 * KALMAN_HALO + 1000
LONG_CHUNK = 2500
SEED = 21


def _noisy_motion_bag(path: Path, samples: int = SAMPLES):
    robot = load_description(ROBOT)
    stamps = START_NS + np.round(np.arange(samples) * NS / RATE_HZ).astype(np.int64)
    t = (stamps - stamps[0]).astype(np.float64) / NS
    w = 2.0 * math.pi * FREQUENCY
    angle = w * t[:, None] + PHASES
    q = AMPLITUDE * np.sin(angle)
    qd = AMPLITUDE * w * np.cos(angle)
    qdd = -AMPLITUDE * w * w * np.sin(angle)
    noisy = q + np.random.default_rng(SEED).normal(0.0, OFFLINE_MEASUREMENT_NOISE, q.shape)
    write_joint_state_bag(path, 'mcap', list(robot.joint_names), stamps, noisy)
    return robot, t, q, qd, qdd


def _efforts(csv_path: Path, names: list[str]) -> np.ndarray:
    header = csv_path.read_text(encoding='utf-8').splitlines()[0].split(',')
    columns = [header.index(f'{name}.effort [N m]') for name in names]
    return np.genfromtxt(csv_path, delimiter=',', skip_header=1)[:, columns]


def test_kalman_efforts_of_a_noisy_bag_match_pinocchio_within_the_filters_error(tmp_path):
    robot, t, q, qd, qdd = _noisy_motion_bag(tmp_path / 'in')
    process_bag(tmp_path / 'in', tmp_path / 'out', differentiator=Differentiator('kalman'),
                progress=False, plots=False, csv=True)
    efforts = _efforts(tmp_path / 'out' / 'loads.csv', list(robot.joint_names))
    assert efforts.shape == (SAMPLES, robot.dof)
    arm = build(robot)
    twin = CausalKalman(1, ORDER, OFFLINE_MEASUREMENT_NOISE, OFFLINE_PROCESS_NOISE)
    for k in range(SAMPLES):
        twin.update(t[k], np.zeros(1))  # the covariance depends on the stamps only
        if k < SETTLE:
            continue
        covariance = twin.covariance[:3, :3]
        jacobians = [np.array(j) for j in
                     pin.computeRNEADerivatives(arm.model, arm.data, q[k], qd[k], qdd[k])]
        variance = sum(covariance[a, b] * np.einsum('ij,ij->i', jacobians[a], jacobians[b])
                       for a in range(3) for b in range(3))
        want = pin.rnea(arm.model, arm.data, q[k], qd[k], qdd[k])
        error = np.abs(efforts[k] - want)
        assert (error <= ERROR_SIGMAS * np.sqrt(variance)).all(), (k, error, np.sqrt(variance))


def test_kalman_chunked_processing_equals_the_whole_series(tmp_path):
    _noisy_motion_bag(tmp_path / 'in', LONG_SAMPLES)
    results = []
    for chunk in (LONG_SAMPLES + 1, LONG_CHUNK):
        out = tmp_path / f'out{chunk}'
        process_bag(tmp_path / 'in', out, differentiator=Differentiator('kalman'), chunk=chunk,
                    progress=False, plots=False, csv=True)
        results.append(np.genfromtxt(out / 'loads.csv', delimiter=',', skip_header=1))
    assert results[0].shape[0] == LONG_SAMPLES
    np.testing.assert_allclose(results[1], results[0], rtol=CHUNK_TOLERANCE,
                               atol=CHUNK_TOLERANCE)


def test_the_command_line_takes_differentiator_kalman(tmp_path, capsys):
    _noisy_motion_bag(tmp_path / 'in')
    code = main([str(tmp_path / 'in'), '-o', str(tmp_path / 'out'), '--differentiator', 'kalman',
                 '--no-plots', '--quiet'])
    assert code == 0, capsys.readouterr().err
    assert '"differentiator": "kalman"' in (tmp_path / 'out' / 'summary.json').read_text()
