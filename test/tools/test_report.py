"""
Report: streaming peaks, plot envelopes, summary text, CSV header, plots, tool helpers.

The shared tool helpers: staged output directory, progress bar.
"""

from __future__ import annotations

import dataclasses
import io
import json

from manip_kinematics.method.outputs import compute_outputs, WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.tools.common import Progress, staged_directory, ToolError
from manip_kinematics.tools.report.load_report import (
    CsvColumns,
    FIGURE_DPI,
    FIGURE_MARGINS,
    FIGURE_SIZE,
    LoadReport,
    write_plots,
    write_summary,
)
from manip_kinematics.tools.report.peaks import (
    Envelope,
    load_series,
    LoadSeries,
    PeakTracker,
    PLOT_POINTS,
)
import numpy as np
import pytest

ROBOT = load_description('angular_3dof')
#: A curve autoscaled into its panel spans its height less matplotlib's 5 % margins each side.
AUTOSCALED_SHARE = 0.8


def synthetic_series(t: np.ndarray, n: int = 3) -> LoadSeries:
    """
    Known curves: speed = t, acceleration = sin, |F_i| = i + cos, |M_i| = t^2.

    Effort_i = -(i+1) sin.
    """
    stamps = (t * 1e9).astype(np.int64) + 5
    joints = np.arange(n)
    return LoadSeries(
        t,
        stamps,
        t.copy(),
        np.sin(t),
        joints + np.cos(t)[:, None],
        np.repeat((t**2)[:, None], n, axis=1),
        -(joints + 1) * np.sin(t)[:, None],
    )


def test_peak_tracker_finds_the_first_largest_magnitude_with_its_sign_across_chunks():
    t = np.linspace(0.0, 2.0 * np.pi, 1001)
    whole = PeakTracker(11)
    whole.update(synthetic_series(t))
    chunked = PeakTracker(11)
    for a in range(0, len(t), 77):
        part = slice(a, a + 77)
        s = synthetic_series(t)
        chunked.update(
            LoadSeries(
                s.t[part],
                s.time_ns[part],
                s.speed[part],
                s.acceleration[part],
                s.force[part],
                s.moment[part],
                s.effort[part],
            )
        )
    for tracker in (whole, chunked):
        speed = tracker.peak(0, 'm/s')
        assert speed.value == pytest.approx(2.0 * np.pi) and speed.sample == 1000
        accel = tracker.peak(1, 'm/s^2')
        assert accel.sample == int(
            np.argmax(np.abs(np.sin(t)))
        )  # first of the two |sin| = 1 maxima
        assert accel.value > 0
        effort = tracker.peak(
            2 + 2 * 3 + 2, 'N m'
        )  # effort of joint 2: -3 sin t, largest |.| at sin = +1
        assert effort.value == pytest.approx(-3.0 * np.sin(t[accel.sample]))
        assert effort.time_s == pytest.approx(t[accel.sample])
        assert effort.stamp_ns == int(t[accel.sample] * 1e9) + 5
    np.testing.assert_array_equal(whole.value, chunked.value)
    np.testing.assert_array_equal(whole.sample, chunked.sample)


def test_envelope_keeps_every_extreme_within_the_point_budget():
    count = 123_457
    t = np.arange(count) / 1000.0
    values = np.column_stack([np.sin(7 * t) + (np.arange(count) == 54_321) * 5.0, -np.cos(3 * t)])
    envelope = Envelope(count, 2)
    for a in range(0, count, 10_000):
        envelope.add(t[a:a + 10_000], values[a:a + 10_000])
    times, curves = envelope.curves()
    assert len(times) <= 2 * (PLOT_POINTS + 1)
    for column in range(2):
        assert curves[:, column].max() == values[:, column].max()
        assert curves[:, column].min() == values[:, column].min()
    spike = int(np.argmax(curves[:, 0]))
    assert times[spike, 0] == t[54_321]
    assert np.all(np.diff(times[:, 0]) >= 0)


def test_short_series_are_plotted_sample_by_sample():
    t = np.linspace(0, 1, 50)
    envelope = Envelope(50, 1)
    envelope.add(t, t[:, None] ** 2)
    times, curves = envelope.curves()
    np.testing.assert_array_equal(times[:, 0], t)
    np.testing.assert_array_equal(curves[:, 0], t**2)


def report_of_motion(
    count: int = 200, csv: io.StringIO | None = None
) -> tuple[LoadReport, np.ndarray]:
    t = np.linspace(0.0, 2.0, count)
    q = np.column_stack([np.sin(t), 0.3 * t, np.cos(t)])
    qd = np.column_stack([np.cos(t), 0.3 + 0 * t, -np.sin(t)])
    qdd = np.column_stack([-np.sin(t), 0 * t, -np.cos(t)])
    outputs = compute_outputs(ROBOT, q, qd, qdd)
    report = LoadReport(ROBOT, count, WrenchFrame.LINK, csv)
    report.add(
        load_series(outputs, t, (t * 1e9).astype(np.int64)),
        CsvColumns.of(outputs, WrenchFrame.LINK, q, qd, qdd),
    )
    return report, np.linalg.norm(outputs.gripper.velocity, axis=1)


def test_summary_peaks_equal_the_series_maxima_and_round_trip_through_json(tmp_path):
    report, speed = report_of_motion()
    summary = report.summary('test', 'motion', {'differentiator': 'none'})
    assert summary.peak_speed.value == speed.max()
    assert summary.peak_speed.unit == 'm/s'
    assert [j.name for j in summary.joints] == list(ROBOT.joint_names)
    write_summary(summary, tmp_path)
    loaded = json.loads((tmp_path / 'summary.json').read_text())
    assert loaded['peak_speed']['value'] == summary.peak_speed.value
    assert loaded['joints'][1]['peak_effort']['unit'] == 'N m'
    text = (tmp_path / 'summary.md').read_text()
    for joint in summary.joints:
        assert (
            f'| {joint.name} | revolute | {joint.peak_force.value:.6g} N at '
            f'{joint.peak_force.time_s:.4f} s'
            in text
        )
    assert f'{summary.peak_speed.value:.6g} m/s' in text


def test_csv_has_one_row_per_sample_and_units_in_the_header():
    stream = io.StringIO()
    report_of_motion(123, stream)
    lines = stream.getvalue().splitlines()
    header = lines[0].split(',')
    assert len(lines) == 1 + 123
    assert all('[' in column and column.endswith(']') for column in header)
    assert {
        'theta1.effort [N m]',
        'phi.|F| [N]',
        'gripper.a_z [m/s^2]',
        'theta2.qdd [rad/s^2]',
    } <= set(header)
    assert all(len(line.split(',')) == len(header) for line in lines[1:])


def test_plots_are_png_files_with_a_figure_per_joint(tmp_path):
    pytest.importorskip('matplotlib')
    report, _ = report_of_motion()
    summary = report.summary('test', 'motion', {})
    written = write_plots(report, summary, tmp_path, markers=[0.5, 1.5])
    assert [p.name for p in written] == ['gripper.png'] + [
        f'joint_{j}.png' for j in ROBOT.joint_names
    ]
    import matplotlib.image

    for path in written:
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert matplotlib.image.imread(path).shape[:2] == (750, 1000)


def test_a_joint_s_plot_does_not_depend_on_the_joint_drawn_before_it(tmp_path):
    pytest.importorskip('matplotlib')
    t = np.linspace(0.0, 2.0, 300)
    series = synthetic_series(t)
    first = series.force.copy(), series.moment.copy(), series.effort.copy()
    for quantity in first:  # joint 0 another curve: 50 times larger, its peak elsewhere
        quantity[:, 0] = 50.0 * (1.0 + t) * np.cos(7.0 * t)
    other = dataclasses.replace(series, force=np.abs(first[0]), moment=np.abs(first[1]),
                                effort=first[2])
    images = {}
    for name, chunk in (('same', series), ('other', other)):
        report = LoadReport(ROBOT, len(t), WrenchFrame.LINK)
        report.add(chunk, None)
        (tmp_path / name).mkdir()
        written = write_plots(report, report.summary('test', name, {}), tmp_path / name)
        images[name] = [path.read_bytes() for path in written]
    assert images['same'][1] != images['other'][1]  # joint 0 differs: the test can see it
    assert images['same'][2:] == images['other'][2:]  # joints 1 and 2: the same pixels
    import matplotlib.image

    panel = FIGURE_SIZE[1] * FIGURE_DPI * (FIGURE_MARGINS['top'] - FIGURE_MARGINS['bottom']) / (
        3 + 2 * FIGURE_MARGINS['hspace'])  # the height of one of the three panels, pixels
    for image in images['same'][1:]:  # each |F| curve (green) fills its panel's height
        rgb = matplotlib.image.imread(io.BytesIO(image))[..., :3]
        green = (np.abs(rgb - np.array([0x2C, 0xA0, 0x2C]) / 255.0) < 0.1).all(axis=-1)
        rows = np.flatnonzero(green.any(axis=1))
        assert rows.max() - rows.min() > AUTOSCALED_SHARE * panel


# --- shared tool helpers ---------------------------------------------------------------------


def test_staged_directory_appears_only_when_complete(tmp_path):
    out = tmp_path / 'out'
    with pytest.raises(RuntimeError):
        with staged_directory(out) as stage:
            (stage / 'half.csv').write_text('1,2')
            assert not out.exists()
            raise RuntimeError('failed midway')
    assert list(tmp_path.iterdir()) == []
    with staged_directory(out) as stage:
        (stage / 'done.csv').write_text('1,2')
    assert (out / 'done.csv').read_text() == '1,2'
    assert [p.name for p in tmp_path.iterdir()] == ['out']
    with pytest.raises(ToolError, match='exists and is not empty'):
        with staged_directory(out):
            pass


class FakeTerminal(io.StringIO):

    def isatty(self) -> bool:
        return True


def test_progress_bar_draws_only_on_a_terminal_and_when_enabled():
    silent = io.StringIO()
    bar = Progress('job', 10, stream=silent)
    bar.advance(10)
    bar.close()
    assert silent.getvalue() == ''
    terminal = FakeTerminal()
    bar = Progress('job', 10, stream=terminal)
    bar.advance(4)
    bar.close()
    assert (
        'job [' in terminal.getvalue()
        and '10/10' not in terminal.getvalue()
        and '4/10' in terminal.getvalue()
    )
    quiet = FakeTerminal()
    bar = Progress('job', 10, enabled=False, stream=quiet)
    bar.advance(10)
    bar.close()
    assert quiet.getvalue() == ''


def test_a_missing_optional_package_is_named_with_the_install_command(monkeypatch):
    import sys

    from manip_kinematics.tools.common import require

    for name in ('rosbags', 'rosbags.highlevel'):
        monkeypatch.setitem(sys.modules, name, None)  # importing them now raises ImportError
    with pytest.raises(
        ToolError, match=r"'rosbags' is needed .* pip install 'manip_kinematics\[offline\]'"
    ):
        require('rosbags.highlevel')


def test_the_node_and_core_do_not_import_the_offline_extras():
    import subprocess
    import sys

    probe = (
        'import sys, manip_kinematics.ros.node, manip_kinematics.method.outputs; '
        'import manip_kinematics.tools; '
        "print(sorted(m for m in ('rosbags', 'matplotlib') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, '-c', probe], capture_output=True, text=True, check=True, timeout=60
    )
    assert result.stdout.strip() == '[]'
