"""
Write msg_examples/.

One JointState per bundled arm and the outputs kinematics_node must give for it, computed by
PINOCCHIO (an independent rigid-body library) on a model built from the description's YAML text by
test/independent_model.py, not by this package's loader or core.

    python test/generate_msg_examples.py           # rewrite msg_examples/*.yaml
    python test/generate_msg_examples.py --check   # exit 1 if a file differs from its output

For each arm ``<arm>`` two files:

- ``<arm>.yaml``: the message alone, in the YAML form ``ros2 topic pub`` accepts. Its stamp is 0,
  so the node uses the receive time; published repeatedly, its velocities are constant, so the
  node's estimated acceleration is 0.
- ``<arm>.expected.yaml``: the joint vectors used (q, qd and qdd = 0, in the robot's joint order)
  and, for every output topic (see manip_kinematics.method.outputs.output_topics), its frame_id and
  Pinocchio's values, wrenches in link axes (the node's default wrench_frame).

The description is read with ``yaml.safe_load`` and turned into a Pinocchio model by
test/independent_model.py (its own rpy and DH math; Pinocchio places the bodies), so neither the
package's loader nor its core contributes a number: a loader bug cannot be baked into the
expected values. Joint, link and frame names come from the same YAML text. The YAML keeps full
float precision (``repr``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `from support import ...`

from manip_kinematics.wire import output_table as contract  # noqa: E402, I100
from support.independent_model import build_from_text, IndependentArm  # noqa: E402
from support.reference_pinocchio import reference  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT_DIR = ROOT / 'msg_examples'
#: The bundled descriptions, read as text (not through the package's loader).
ROBOTS_DIR = ROOT / 'config' / 'robots'
#: Agreement the node must reach with these values (SI units).
TOLERANCE = 1e-9

#: name order in the message (a real driver's, where it differs from the chain order), q and qd.
EXAMPLES: dict[str, dict[str, Any]] = {
    'angular_3dof': {
        'name': ['phi', 'theta1', 'theta2'],
        'position': [0.5, 0.6, 0.9],
        'velocity': [0.3, -0.4, 0.6],
    },
    'spherical_3dof': {
        'name': ['phi', 'theta', 'r'],
        'position': [0.4, 0.8, 0.6],  # r > 0
        'velocity': [0.5, -0.3, 0.2],
    },
    'cylindrical_3dof': {
        'name': ['phi', 'z', 'r'],
        'position': [0.7, 0.3, 0.45],
        'velocity': [-0.4, 0.1, 0.25],
    },
    'cartesian_3dof': {
        'name': ['x', 'y', 'z'],
        'position': [0.3, 0.2, 0.4],
        'velocity': [0.1, -0.2, 0.15],
    },
    'ur5e': {  # the order the UR driver publishes in
        'name': ['elbow_joint', 'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
                 'wrist_2_joint', 'wrist_3_joint'],
        'position': [1.4, -1.1, 0.2, -1.6, -1.57, 0.3],
        'velocity': [0.4, -0.3, 0.2, 0.5, -0.6, 0.8],
    },
}


def independent_arm(arm: str) -> IndependentArm:
    """Pinocchio's model of the bundled description ``arm``, from its YAML text."""
    return build_from_text((ROBOTS_DIR / f'{arm}.yaml').read_text(encoding='utf-8'))


def joint_vectors(arm: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Return the description's joint names and the example's q, qd in its joint order."""
    joint_names = independent_arm(arm).joint_names
    example = EXAMPLES[arm]
    index = {name: k for k, name in enumerate(example['name'])}
    missing = [n for n in joint_names if n not in index]
    if missing:
        raise SystemExit(f'{arm}: example lacks joints {missing}')
    q = np.array([example['position'][index[n]] for n in joint_names])
    qd = np.array([example['velocity'][index[n]] for n in joint_names])
    return list(joint_names), q, qd


def topic_entries(
    model: IndependentArm, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> dict[str, Any]:
    """
    Return every output topic in publication order, its frame_id and Pinocchio's values.

    README's topic table: the gripper topics, one ``reactions/<joint>`` per joint in link axes,
    ``joint_efforts``.
    """
    ref = reference(model, q, qd, qdd)
    at_m_base_axes = model.gripper_name + '_base_axes'  # docs/frames.md: at M, base axes
    stamped_frames = {
        contract.TWIST_STAMPED_TOPIC: at_m_base_axes,
        contract.ACCEL_STAMPED_TOPIC: at_m_base_axes,
        contract.TWIST_LOCAL_STAMPED_TOPIC: model.gripper_name,
        contract.ACCEL_LOCAL_STAMPED_TOPIC: model.gripper_name,
    }
    types = {
        contract.TWIST_TOPIC: contract.TWIST_TYPE,
        contract.ACCEL_TOPIC: contract.ACCEL_TYPE,
        contract.TWIST_LOCAL_TOPIC: contract.TWIST_TYPE,
        contract.ACCEL_LOCAL_TOPIC: contract.ACCEL_TYPE,
        contract.TWIST_STAMPED_TOPIC: contract.TWIST_STAMPED_TYPE,
        contract.ACCEL_STAMPED_TOPIC: contract.ACCEL_STAMPED_TYPE,
        contract.TWIST_LOCAL_STAMPED_TOPIC: contract.TWIST_STAMPED_TYPE,
        contract.ACCEL_LOCAL_STAMPED_TOPIC: contract.ACCEL_STAMPED_TYPE,
    }
    topics: dict[str, Any] = {}
    for topic, (linear, angular) in contract.GRIPPER_FIELDS.items():
        entry: dict[str, Any] = {'type': types[topic]}
        if topic in stamped_frames:
            entry['frame_id'] = stamped_frames[topic]
        entry.update(linear=_floats(getattr(ref, linear)), angular=_floats(getattr(ref, angular)))
        topics[topic] = entry
    for i, (joint, link) in enumerate(zip(model.joint_names, model.link_names)):
        topics[contract.REACTIONS_PREFIX + joint] = {
            'type': contract.WRENCH_STAMPED_TYPE, 'frame_id': link,
            'force': _floats(ref.force_local[i]), 'torque': _floats(ref.moment_local[i]),
        }
    topics[contract.EFFORTS_TOPIC] = {
        'type': contract.JOINT_STATE_TYPE,
        'frame_id': model.base_frame,
        'name': list(model.joint_names),
        'position': _floats(q),
        'velocity': _floats(qd),
        'effort': _floats(ref.effort),
    }
    return topics


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values).ravel()]


def message_document(arm: str) -> dict[str, Any]:
    example = EXAMPLES[arm]
    return {
        'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''},
        'name': list(example['name']),
        'position': _floats(example['position']),
        'velocity': _floats(example['velocity']),
        'effort': [],
    }


def expected_document(arm: str) -> dict[str, Any]:
    """
    Pinocchio's value of every output topic for the example (qdd = 0).

    On the model built from the description's YAML text.
    """
    names, q, qd = joint_vectors(arm)
    qdd = np.zeros(len(names))
    topics = topic_entries(independent_arm(arm), q, qd, qdd)
    return {
        'description': arm,
        'message': f'{arm}.yaml',
        'computed_by': "Pinocchio on test/independent_model.py's model of the YAML, "
        'via test/generate_msg_examples.py',
        'wrench_frame': 'link',
        'tolerance': TOLERANCE,
        'joints': names,
        'q': _floats(q),
        'qd': _floats(qd),
        'qdd': _floats(qdd),
        'outputs': topics,
    }


class _Dumper(yaml.SafeDumper):
    """Safe YAML without anchors/aliases (each list written out where it is used)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(document: dict[str, Any]) -> str:
    return yaml.dump(document, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)


def message_text(arm: str) -> str:
    header = (
        f'# sensor_msgs/msg/JointState for the bundled {arm} description '
        '(YAML for ros2 topic pub):\n'
        '#   ros2 topic pub -r 100 /joint_states sensor_msgs/msg/JointState '
        f'"$(cat {arm}.yaml)"\n'
        f'# Zero stamp: the node uses the receive time. Published repeatedly, the velocities are\n'
        f'# constant, so the estimated acceleration is 0. Expected outputs, by Pinocchio:\n'
        f'# {arm}.expected.yaml (written by test/generate_msg_examples.py; do not edit by hand).\n'
    )
    return header + _dump(message_document(arm))


def expected_text(arm: str) -> str:
    header = (
        f'# Outputs of kinematics_node (description: {arm}) for {arm}.yaml published repeatedly\n'
        '# (constant velocities, so qdd = 0), computed by PINOCCHIO with '
        'test/generate_msg_examples.py.\n'
        '# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the '
        'joint origin.\n'
    )
    return header + _dump(expected_document(arm))


def files() -> dict[Path, str]:
    out: dict[Path, str] = {}
    for arm in EXAMPLES:
        out[OUT_DIR / f'{arm}.yaml'] = message_text(arm)
        out[OUT_DIR / f'{arm}.expected.yaml'] = expected_text(arm)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='only compare with the files on disk')
    args = parser.parse_args(argv)
    stale = []
    for path, text in files().items():
        if args.check:
            if not path.is_file() or path.read_text(encoding='utf-8') != text:
                stale.append(path.name)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding='utf-8')
            print(f'wrote {path}')
    if stale:
        print('stale msg_examples (run test/generate_msg_examples.py): ' + ', '.join(stale))
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
