"""
The node's parameters: one table of declarations (type, default, range, description).

Their start-up validation. The payload parameters' runtime values and parsing are
:mod:`manip_kinematics.model.payload`'s (re-exported here).

Every parameter is declared with a ``ParameterDescriptor``; numeric ones with a range carry a
``FloatingPointRange`` or ``IntegerRange``. Parameters that shape the node's topics, its model or
its estimator are read-only after start-up (set them with ``-p`` or ``--params-file``); the
payload, ``echo_period`` and ``estimator.kalman.process_noise`` can change at runtime.
``config/kinematics_node.params.yaml`` lists every parameter with its default, keyed ``/**`` so
that it applies under any node name and namespace.

A double parameter takes an integer value as that double (``max_age:=1``, ``max_age: 1`` in a
params file, ``echo_period:=1`` from a launch argument, all typed as integers by YAML), at
start-up (:func:`declare`) and at runtime (:func:`integer_widening`); integer arrays likewise for
double arrays. The parameter's type stays double.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
import math
import sys
import textwrap
from typing import Any

from manip_kinematics.errors import Problem, ProblemsError
from manip_kinematics.method.observer import DEFAULT_GAIN, DEFAULT_THRESHOLD_FACTOR, MAX_GAIN
from manip_kinematics.model.description import RigidBody
from manip_kinematics.model.payload import (
    INERTIA_TERMS,
    PAYLOAD_COM,
    PAYLOAD_INERTIA_PREFIX,
    PAYLOAD_MASS,
)
from manip_kinematics.stream.external_loads import LONGEST_DURATION_S
from manip_kinematics.stream.joint_stream import ESTIMATORS
from manip_kinematics.wire.output_table import gates, Output, TABLE
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

#: Public names.
__all__ = [
    'COMPUTE_PATH_CHOICES', 'EFFORT_MEANINGS', 'ESTIMATOR_CHOICES', 'EXECUTOR_CHOICES',
    'EXTERNAL_SPECS', 'HELP_WIDTH', 'INPUT_QOS_CHOICES', 'LONGEST_DURATION_S',
    'OFF_CHAIN_CHOICES', 'OUTPUT_SPECS', 'PROCESS_NOISE', 'RCLPY_PARAMETERS_HELP',
    'ROS_ARGUMENTS_HELP', 'SOURCE_SPECS', 'STREAM_PARAMETERS', 'WRENCH_CONVENTIONS',
    'WRENCH_FRAMES', 'ParameterError',
    'ParameterSpec', 'ParameterValue', 'declare', 'gate_specs', 'integer_widening',
    'parameter_help', 'payload_specs', 'stream_specs', 'wants_help', 'widened',
]

ParameterValue = str | bool | int | float | list[float]

WRENCH_FRAMES = ('link', 'base')
INPUT_QOS_CHOICES = ('reliable', 'sensor_data')
OFF_CHAIN_CHOICES = ('error', 'ignore', 'lump')
EXECUTOR_CHOICES = ('single', 'events')
COMPUTE_PATH_CHOICES = ('auto', 'numpy', 'compiled')

#: Stream parameters and the ``StreamConfig`` field each one sets.
STREAM_PARAMETERS: dict[str, str] = {
    'estimator.window': 'window',
    'estimator.order': 'order',
    'max_age': 'max_age',
    'reset_gap': 'reset_gap',
    'limits.max_abs_position': 'max_abs_position',
    'limits.max_abs_velocity': 'max_abs_velocity',
    'limits.max_abs_effort': 'max_abs_effort',
    'estimator.method': 'estimator',
    'estimator.kalman.process_noise': 'process_noise',
    'estimator.kalman.position_noise': 'position_noise',
    'estimator.kalman.velocity_noise': 'velocity_noise',
}
#: The stream parameter that can change at runtime (the Kalman filters take it from the next step).
PROCESS_NOISE = 'estimator.kalman.process_noise'

_INF = math.inf


class ParameterError(ProblemsError):
    """
    Start-up parameters are invalid.

    ``items`` lists each problem, its path starting with the parameter name (``problems``: their
    lines).
    """

    def __init__(self, problems: Sequence[Problem | str]) -> None:
        lines = '\n'.join(f'  - {p}' for p in problems)
        super().__init__(problems, f'invalid parameters: {len(problems)} problem(s)\n{lines}')


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter: name, default (its type is the parameter's type), description.

    Optional: a numeric ``range`` ``(low, high)`` (inclusive), allowed string ``choices`` or an
    array ``length``.
    """

    name: str
    default: ParameterValue
    description: str
    read_only: bool = True
    range: tuple[float, float] | None = None  # noqa: A003 - as ROS names it
    choices: tuple[str, ...] = ()
    length: int | None = None

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(
            name=self.name, type=_parameter_type(self.default), description=self.description,
            read_only=self.read_only,
        )
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.length is not None:
            d.additional_constraints = f'exactly {self.length} numbers'
        if self.range is not None:
            low, high = self.range
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
            else:
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
                ]
        return d

    def problem(self, value: Any) -> Problem | None:
        """Why ``value`` is not acceptable for this parameter, or None."""
        if self.choices and value not in self.choices:
            return Problem(self.name, f"{value!r} is not one of {', '.join(self.choices)}")
        if self.length is not None:
            values = list(value)
            if len(values) != self.length:
                return Problem(self.name, f'expected {self.length} numbers, got {len(values)}')
            if not all(math.isfinite(v) for v in values):
                return Problem(self.name, f'expected finite numbers, got {values}')
        if self.range is not None:
            low, high = self.range
            if not (low <= value <= high):  # also rejects NaN
                return Problem(self.name, f'{value!r} is outside [{low}, {high}]')
        return None


def _parameter_type(default: ParameterValue) -> int:
    """Return the ``ParameterType`` of ``default``'s type (an int; the message is untyped)."""
    if isinstance(default, bool):
        return int(ParameterType.PARAMETER_BOOL)
    if isinstance(default, int):
        return int(ParameterType.PARAMETER_INTEGER)
    if isinstance(default, float):
        return int(ParameterType.PARAMETER_DOUBLE)
    if isinstance(default, str):
        return int(ParameterType.PARAMETER_STRING)
    return int(ParameterType.PARAMETER_DOUBLE_ARRAY)


# --- the table -------------------------------------------------------------------------------


def gate_specs(
    table: Sequence[Output] = TABLE, estimate: bool = False
) -> tuple[ParameterSpec, ...]:
    """
    Return the ``publish_*`` parameters of the output table's rows.

    Of the ``estimate`` rows or of the others, in order of first use: name, default and
    description from each :class:`~manip_kinematics.wire.output_table.Gate`.
    """
    return tuple(ParameterSpec(g.name, g.default, g.description) for g in gates(table, estimate))


SOURCE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        'description',
        'angular_3dof',
        'Robot description: a YAML file path or a bundled name (angular_3dof, spherical_3dof, '
        'cylindrical_3dof, cartesian_3dof, ur5e). Ignored when a URDF source is set.',
    ),
    ParameterSpec('urdf_path', '', "URDF file to read the chain from ('' = unused)."),
    ParameterSpec('robot_description', '', "URDF XML text to read the chain from ('' = unused)."),
    ParameterSpec(
        'robot_description_topic',
        '',
        "Topic serving the URDF as std_msgs/String, transient-local ('' = off), e.g. "
        '/robot_description. Nothing is published until it arrives.',
    ),
    ParameterSpec(
        'base_link',
        '',
        'URDF: first link of the chain (the base frame). Required with a URDF source.',
    ),
    ParameterSpec(
        'tip_link',
        '',
        'URDF: last link of the chain; its origin (plus tip_offset) is the gripper centre M. '
        'Required with a URDF source.',
    ),
    ParameterSpec(
        'tip_offset',
        [0.0] * 6,
        'URDF: fixed gripper offset in the tip link [x, y, z, roll, pitch, yaw] ' '(m, rad).',
        length=6,
    ),
    ParameterSpec(
        'gripper_frame',
        '',
        'URDF: name of the gripper frame when tip_offset is not zero '
        "('' = <tip_link>_gripper); never the name of a link of the URDF. With a zero "
        "tip_offset the gripper frame is the tip link's.",
    ),
    ParameterSpec(
        'off_chain_links',
        'error',
        'URDF: links hanging off the chain on moving joints: error, ignore, or lump (rigidly).',
        choices=OFF_CHAIN_CHOICES,
    ),
)

OUTPUT_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        'frame_prefix',
        '',
        'Prepended to every frame_id the node publishes (base, link and gripper '
        "frames), as robot_state_publisher's frame_prefix: plain concatenation, no '/' "
        'added.',
    ),
    ParameterSpec(
        'wrench_frame',
        'link',
        'Axes of reactions/<joint>: link (the frame of the link the joint moves) or base. '
        'The moment is about the joint origin either way.',
        choices=WRENCH_FRAMES,
    ),
    ParameterSpec(
        'input_qos',
        'reliable',
        'QoS of the joint_states subscription: reliable (depth 100) or sensor_data (best '
        'effort, depth 5).',
        choices=INPUT_QOS_CHOICES,
    ),
    *gate_specs(),  # publish_unstamped, publish_local, ...: the output table's gates
    ParameterSpec(
        'publish_serialized',
        True,
        "Publish the outputs as serialized (CDR) messages laid out once, checked against rclpy's "
        'serializer at start-up (message objects if the check fails); false: message objects.',
    ),
    ParameterSpec(
        'executor',
        'events',
        'Executor main() spins the node with: events (rclpy.experimental.EventsExecutor, driven '
        'by spin_once; a third of the CPU per input, p99 within 2 ms at 1 kHz) or single '
        '(SingleThreadedExecutor, which rebuilds its wait set on every spin).',
        choices=EXECUTOR_CHOICES,
    ),
    ParameterSpec(
        'compute_path',
        'auto',
        'Per-sample core: auto (the compiled kernel when it is built, else the numpy '
        'core, with a warning), numpy, or compiled (start-up fails, saying why, when '
        'it is not built).',
        choices=COMPUTE_PATH_CHOICES,
    ),
    ParameterSpec(
        'diagnostics_period', 1.0, 'Period of /diagnostics (s); 0 = off.', range=(0.0, 3600.0)
    ),
    ParameterSpec(
        'echo_period',
        0.0,
        'Log a one-line summary (|v_M|, |a_M|, efforts) at most this often (s); 0 = off.',
        read_only=False,
        range=(0.0, 3600.0),
    ),
)

WRENCH_CONVENTIONS = ('on_gripper', 'by_gripper')
ESTIMATOR_CHOICES = ('residual', 'momentum_observer')
EFFORT_MEANINGS = ('description', 'torque', 'current', 'gravity_compensated', 'none')

#: Loads from outside the arm (issue 14, docs/external_loads.md): the tool_wrench input and the
#: outputs of the external wrench estimate. Read-only after start-up.
EXTERNAL_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec('tool_wrench.enabled', False,
                  'Subscribe to tool_wrench (geometry_msgs/WrenchStamped, best effort) and add '
                  'the wrench it carries on the gripper to reactions/* and joint_efforts.'),
    ParameterSpec('tool_wrench.convention', 'on_gripper',
                  "What tool_wrench's numbers are: on_gripper (the environment's wrench on the "
                  "gripper; a compensated wrist sensor's tool-on-sensor reading) or by_gripper "
                  "(the gripper's wrench on the environment; its negative).",
                  choices=WRENCH_CONVENTIONS),
    ParameterSpec('effort_meaning', 'description',
                  "What joint_states' efforts are: description (as the description's drive: "
                  'blocks say, per joint; default torque), torque (N m or N at the joint), '
                  'current (A; torque constant and gear ratio from the description), '
                  'gravity_compensated (the driver subtracted the gravity torque) or none '
                  '(ignored: no external wrench or residual). docs/drives.md.',
                  choices=EFFORT_MEANINGS),
    *gate_specs(estimate=True),  # publish_external_wrench, publish_effort_residual, ...
    # issue 22, docs/contact.md
    ParameterSpec('external_estimator', 'residual',
                  'How gripper/external_wrench and joint_efforts_residual are estimated: residual '
                  '(measured minus model efforts, with the estimated accelerations) or '
                  'momentum_observer (no accelerations; tau_ext through a first-order filter of '
                  'gain observer.gain, with collision detection on /diagnostics).',
                  choices=ESTIMATOR_CHOICES),
    ParameterSpec('observer.gain', [DEFAULT_GAIN],
                  'Momentum observer gain K_O (1/s): one number for every joint, or one per '
                  f'joint, each in (0, {MAX_GAIN:g}].'),
    ParameterSpec('contact.threshold', [0.0],
                  'Contact when |tau_ext| of a joint exceeds this (N m or N; off below half of '
                  'it): one number for every joint, or one per joint; [0.0]: set from the first '
                  'contact.calibration s of free motion (contact.factor x rms).'),
    ParameterSpec('contact.calibration', 2.0,
                  'Free motion after start-up that sets the contact thresholds (s).',
                  range=(0.0, 3600.0)),
    ParameterSpec('contact.factor', DEFAULT_THRESHOLD_FACTOR,
                  'Contact threshold = factor x rms of tau_ext over the calibration.',
                  range=(0.0, 1e6)),
    ParameterSpec('contact.floor', 0.0,
                  'Lowest threshold the calibration sets (N m or N): for what free motion '
                  'shows too rarely for its rms, e.g. friction peaks at velocity reversals.',
                  range=(0.0, 1e6)),
)

#: Ranges of the stream parameters (their defaults come from ``StreamConfig``; ``None``: choices).
_STREAM_DOCS: dict[str, tuple[str, tuple[float, float] | None]] = {
    'estimator.method': (
        'How q_dot and q_ddot are estimated from joint_states: savgol (causal Savitzky-Golay '
        'fit of estimator.window samples; the compiled fast path) or kalman (a Kalman filter '
        'on a polynomial motion model, estimator.kalman.*; the Python path). '
        'docs/estimation.md gives the setting per rate and encoder noise.',
        None,
    ),
    'estimator.kalman.process_noise': (
        "kalman: spectral density q of the jerk's random walk (rad^2/s^7 or m^2/s^7), > 0; "
        '10 meets the effort targets at 100 Hz to 1 kHz (docs/estimation.md). Runtime.',
        (0.0, _INF),
    ),
    'estimator.kalman.position_noise': (
        'kalman: standard deviation of the position noise (rad or m), > 0.',
        (0.0, _INF),
    ),
    'estimator.kalman.velocity_noise': (
        'kalman: standard deviation of the measured-velocity noise (rad/s or m/s), > 0.',
        (0.0, _INF),
    ),
    'estimator.window': (
        'Samples in the causal Savitzky-Golay window (>= estimator.order + 2); kalman: samples '
        'before the first estimate, at least 50.',
        (2, 10_000),
    ),
    'estimator.order': (
        'Order of the fit to measured velocities; positions are fitted with order + 1.',
        (1, 10),
    ),
    'max_age': (
        "Largest age (s) of a joint's newest value for it to count as fresh when merging.",
        (0.0, LONGEST_DURATION_S),
    ),
    'reset_gap': (
        'A stamp gap longer than this (s) resets the estimator.',
        (0.0, LONGEST_DURATION_S),
    ),
    'limits.max_abs_position': (
        'Reject messages with |position| above this (rad or m).',
        (0.0, _INF),
    ),
    'limits.max_abs_velocity': (
        'Reject messages with |velocity| above this (rad/s or m/s).',
        (0.0, _INF),
    ),
    'limits.max_abs_effort': ('Reject messages with |effort| above this (N m or N).', (0.0, _INF)),
}


def stream_specs(config_type: type) -> tuple[ParameterSpec, ...]:
    """Specs of the stream parameters, defaults taken from the ``StreamConfig`` dataclass."""
    defaults: dict[str, Any] = {f.name: f.default for f in fields(config_type)}
    specs = []
    for name, field_name in STREAM_PARAMETERS.items():
        doc, value_range = _STREAM_DOCS[name]
        given = defaults[field_name]
        if isinstance(given, str):
            specs.append(ParameterSpec(name, given, doc, choices=ESTIMATORS))
            continue
        integer = isinstance(given, int) and not isinstance(given, bool)
        default: int | float = int(given) if integer else float(given)
        specs.append(ParameterSpec(name, default, doc, read_only=name != PROCESS_NOISE,
                                   range=value_range))
    return tuple(specs)


def payload_specs(payload: RigidBody) -> tuple[ParameterSpec, ...]:
    """Specs of the payload parameters, defaults from ``payload`` (the description's)."""
    inertia = payload.inertia
    values = dict(
        zip(
            INERTIA_TERMS,
            (
                inertia[0, 0],
                inertia[1, 1],
                inertia[2, 2],
                inertia[0, 1],
                inertia[0, 2],
                inertia[1, 2],
            ),
        )
    )
    specs = [
        ParameterSpec(
            PAYLOAD_MASS,
            float(payload.mass),
            'Payload mass (kg), fixed in the gripper frame.',
            read_only=False,
            range=(0.0, _INF),
        ),
        ParameterSpec(
            PAYLOAD_COM,
            [float(v) for v in payload.com],
            'Payload centre of mass in the gripper frame (m).',
            read_only=False,
            length=3,
        ),
    ]
    for term in INERTIA_TERMS:
        diagonal = term in ('ixx', 'iyy', 'izz')
        specs.append(ParameterSpec(
            PAYLOAD_INERTIA_PREFIX + term, float(values[term]),
            f'Payload inertia term {term} (kg m^2) about its centre of mass, gripper axes.',
            read_only=False, range=(0.0, _INF) if diagonal else None,
        ))
    return tuple(specs)


# --- declaring and reading -------------------------------------------------------------------


def widened(spec: ParameterSpec, value: Any) -> ParameterValue | None:
    """
    Return ``value`` as ``spec``'s type when it is integers where the parameter is doubles.

    An integer for a double, integers for a double array; ``None`` otherwise. YAML, and so ``-p``,
    ``--params-file`` and launch arguments, types ``1`` as an integer and ``[0, 0, 1]`` as an
    integer array; ROS would refuse them for a double parameter.
    """
    if isinstance(spec.default, bool) or isinstance(value, (bool, str, bytes)):
        return None
    if isinstance(spec.default, float) and isinstance(value, int):
        return float(value)
    if isinstance(spec.default, list) and isinstance(value, Sequence) and len(value) > 0:
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
    return None


def integer_widening(
    specs: Sequence[ParameterSpec],
) -> Callable[[list[Parameter]], list[Parameter]]:
    """
    Return a pre-set parameters callback that widens integers to doubles.

    For ``Node.add_pre_set_parameters_callback``: it turns the integers given to double parameters
    of ``specs`` into doubles (:func:`widened`), so that ``set_parameters`` with ``echo_period`` 1
    sets 1.0 instead of failing on its type.
    """
    by_name = {spec.name: spec for spec in specs}

    def widen(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            value = widened(spec, parameter.value) if spec is not None else None
            out.append(parameter if value is None else Parameter(parameter.name, value=value))
        return out

    return widen


def _override(node: Node, name: str) -> Any:
    """
    Return the value that the overrides (``-p``, ``--params-file``) give ``name``.

    Read through the public API: declared as a dynamically typed stand-in, read, undeclared.
    """
    value = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True)).value
    node.undeclare_parameter(name)
    return value


def _declare_one(node: Node, spec: ParameterSpec) -> Any:
    """Declare ``spec``; an integer override of a double parameter is declared as its double."""
    try:
        return node.declare_parameter(spec.name, spec.default, spec.descriptor())
    except InvalidParameterTypeException:
        value = widened(spec, _override(node, spec.name))
        if value is None:
            raise
        return node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=True)


def declare(
    node: Node, specs: Sequence[ParameterSpec]
) -> tuple[dict[str, Any], list[Problem]]:
    """
    Declare ``specs`` on ``node``; return their values and the problems found.

    Each naming its parameter. An integer given to a double parameter is taken as that double
    (:func:`widened`). A value ROS refuses (wrong type, out of range) is reported and the default
    kept, so that every bad key is reported at once.
    """
    values: dict[str, Any] = {}
    problems: list[Problem] = []
    for spec in specs:
        try:
            parameter = _declare_one(node, spec)
        except ParameterException as exc:
            problems.append(Problem(spec.name, _exception_reason(exc)))
            parameter = node.declare_parameter(
                spec.name, spec.default, spec.descriptor(), ignore_override=True
            )
        value = parameter.value
        if isinstance(spec.default, list):
            value = [float(v) for v in value]
        problem = spec.problem(value)
        if problem is not None:
            problems.append(problem)
            value = spec.default
        values[spec.name] = value
    return values, problems


def wants_help(args: Sequence[str] | None) -> bool:
    """
    Whether a command line (``sys.argv`` when ``None``) asks for help.

    ``-h`` or ``--help`` outside a ``--ros-args`` block.
    """
    arguments = sys.argv[1:] if args is None else list(args)
    inside = False
    for argument in arguments:
        if argument == '--ros-args':
            inside = True
        elif argument == '--':
            inside = False
        elif not inside and argument in ('-h', '--help'):
            return True
    return False


#: The ROS arguments every executable takes after ``--ros-args`` (rcl's syntax), for ``--help``.
ROS_ARGUMENTS_HELP = (
    'ROS arguments (after --ros-args; end them with --):',
    '  -p NAME:=VALUE        set a parameter; VALUE in YAML (-p description:=ur5e, -p NAME:=1.5,',
    "                        a list: -p NAME:='[0.0, 0.1]'; an integer is taken for a double)",
    '  --params-file FILE    parameters from a YAML file (keyed by node name, or /**)',
    '  -r FROM:=TO           remap a topic (-r joint_states:=/arm/joint_states), the node name',
    '                        (-r __node:=NAME) or the namespace (-r __ns:=/NS)',
    '  --log-level LEVEL     debug, info, warn, error or fatal',
)
#: rclpy's own parameters, declared on every node.
RCLPY_PARAMETERS_HELP = (
    "  use_sim_time (default False) [runtime]: ROS time from /clock (rclpy's own).",
    '  start_type_description_service (default True): serve ~/get_type_description '
    "(rclpy's own).",
)
#: Columns of a ``--help`` text.
HELP_WIDTH = 99


def parameter_help(program: str, summary: str, specs: Sequence[ParameterSpec],
                   notes: Sequence[str] = ()) -> str:
    """
    Return the ``--help`` text of an executable whose settings are ROS parameters.

    The usage, ``summary``, the ROS arguments (:data:`ROS_ARGUMENTS_HELP`), one line per
    parameter (name, default, range or choices, ``[runtime]`` when it can change after start-up,
    description; rclpy's own last), then ``notes``, one paragraph each.
    """
    lines = [f'usage: ros2 run manip_kinematics {program} [-h] [--ros-args -p NAME:=VALUE ...]',
             '', *textwrap.wrap(summary, HELP_WIDTH, break_on_hyphens=False), '',
             *ROS_ARGUMENTS_HELP, '', 'parameters:']
    for spec in specs:
        limits = ''
        if spec.range is not None:
            limits = f' in [{spec.range[0]:g}, {spec.range[1]:g}]'
        elif spec.choices:
            limits = f"; one of {', '.join(spec.choices)}"
        runtime = '' if spec.read_only else ' [runtime]'
        lines += textwrap.wrap(f'{spec.name} (default {spec.default!r}{limits}){runtime}: '
                               f'{spec.description}', HELP_WIDTH, initial_indent='  ',
                               subsequent_indent='      ', break_on_hyphens=False)
    lines += RCLPY_PARAMETERS_HELP
    for note in notes:
        lines += ['', *textwrap.wrap(note, HELP_WIDTH, break_on_hyphens=False)]
    return '\n'.join(lines) + '\n'


def _exception_reason(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
