"""Write msg_examples/: one JointState per bundled arm and the outputs kinematics_node must give
for it, computed by PINOCCHIO (test/reference_pinocchio.py, an independent rigid-body library),
not by this package's core.

    python test/generate_msg_examples.py           # rewrite msg_examples/*.yaml
    python test/generate_msg_examples.py --check   # exit 1 if a file differs from what it would write

For each arm ``<arm>`` two files:

- ``<arm>.yaml``: the message alone, in the YAML form ``ros2 topic pub`` accepts. Its stamp is 0,
  so the node uses the receive time; published repeatedly, its velocities are constant, so the
  node's estimated acceleration is 0.
- ``<arm>.expected.yaml``: the joint vectors used (q, qd and qdd = 0, in the robot's joint order)
  and, for every output topic (see manip_kinematics.outputs.output_topics), its frame_id and
  Pinocchio's values, wrenches in link axes (the node's default wrench_frame).

The description (model) is read with the package's loader; every number of the outputs is
Pinocchio's. The YAML keeps full float precision (``repr``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_pinocchio import build, reference, topic_values  # noqa: E402

from manip_kinematics import outputs as contract  # noqa: E402
from manip_kinematics.description import load_description  # noqa: E402
from manip_kinematics.outputs import WrenchFrame, output_topics  # noqa: E402

OUT_DIR = Path(__file__).resolve().parent.parent / "msg_examples"
#: Agreement the node must reach with these values (SI units).
TOLERANCE = 1e-9

#: name order in the message (a real driver's, where it differs from the chain order), q and qd.
EXAMPLES: dict[str, dict[str, Any]] = {
    "angular_3dof": {
        "name": ["phi", "theta1", "theta2"],
        "position": [0.5, 0.6, 0.9],
        "velocity": [0.3, -0.4, 0.6],
    },
    "spherical_3dof": {
        "name": ["phi", "theta", "r"],
        "position": [0.4, 0.8, 0.6],  # r > 0
        "velocity": [0.5, -0.3, 0.2],
    },
    "cylindrical_3dof": {
        "name": ["phi", "z", "r"],
        "position": [0.7, 0.3, 0.45],
        "velocity": [-0.4, 0.1, 0.25],
    },
    "cartesian_3dof": {
        "name": ["x", "y", "z"],
        "position": [0.3, 0.2, 0.4],
        "velocity": [0.1, -0.2, 0.15],
    },
    "ur5e": {  # the order the UR driver publishes in
        "name": ["elbow_joint", "shoulder_lift_joint", "shoulder_pan_joint", "wrist_1_joint",
                 "wrist_2_joint", "wrist_3_joint"],
        "position": [1.4, -1.1, 0.2, -1.6, -1.57, 0.3],
        "velocity": [0.4, -0.3, 0.2, 0.5, -0.6, 0.8],
    },
}


def joint_vectors(arm: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The robot's joint names and the example's q, qd in the robot's joint order."""
    robot = load_description(arm)
    example = EXAMPLES[arm]
    index = {name: k for k, name in enumerate(example["name"])}
    missing = [n for n in robot.joint_names if n not in index]
    if missing:
        raise SystemExit(f"{arm}: example lacks joints {missing}")
    q = np.array([example["position"][index[n]] for n in robot.joint_names])
    qd = np.array([example["velocity"][index[n]] for n in robot.joint_names])
    return list(robot.joint_names), q, qd


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values).ravel()]


def message_document(arm: str) -> dict[str, Any]:
    example = EXAMPLES[arm]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "name": list(example["name"]),
        "position": _floats(example["position"]),
        "velocity": _floats(example["velocity"]),
        "effort": [],
    }


def expected_document(arm: str) -> dict[str, Any]:
    """Pinocchio's value of every output topic for the example (qdd = 0)."""
    robot = load_description(arm)
    names, q, qd = joint_vectors(arm)
    qdd = np.zeros(robot.dof)
    ref = reference(build(robot), q, qd, qdd)
    values = topic_values(robot, ref, "link")
    topics: dict[str, Any] = {}
    for topic in output_topics(robot, WrenchFrame.LINK):
        entry: dict[str, Any] = {"type": topic.type}
        if topic.frame_id is not None:
            entry["frame_id"] = topic.frame_id
        if topic.name == contract.EFFORTS_TOPIC:
            entry.update(name=names, position=_floats(q), velocity=_floats(qd), effort=_floats(ref.effort))
        elif topic.type == contract.WRENCH_STAMPED_TYPE:
            force, torque = values[topic.name]
            entry.update(force=_floats(force), torque=_floats(torque))
        else:
            linear, angular = values[topic.name]
            entry.update(linear=_floats(linear), angular=_floats(angular))
        topics[topic.name] = entry
    return {
        "description": arm,
        "message": f"{arm}.yaml",
        "computed_by": "Pinocchio (test/reference_pinocchio.py) via test/generate_msg_examples.py",
        "wrench_frame": "link",
        "tolerance": TOLERANCE,
        "joints": names,
        "q": _floats(q),
        "qd": _floats(qd),
        "qdd": _floats(qdd),
        "outputs": topics,
    }


class _Dumper(yaml.SafeDumper):
    """Safe YAML without anchors/aliases (each list written out where it is used)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(document: dict[str, Any]) -> str:
    return yaml.dump(document, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)


def message_text(arm: str) -> str:
    header = (
        f"# sensor_msgs/msg/JointState for the bundled {arm} description (YAML for ros2 topic pub):\n"
        f"#   ros2 topic pub -r 100 /joint_states sensor_msgs/msg/JointState \"$(cat {arm}.yaml)\"\n"
        f"# Zero stamp: the node uses the receive time. Published repeatedly, the velocities are\n"
        f"# constant, so the estimated acceleration is 0. Expected outputs, by Pinocchio:\n"
        f"# {arm}.expected.yaml (written by test/generate_msg_examples.py; do not edit by hand).\n"
    )
    return header + _dump(message_document(arm))


def expected_text(arm: str) -> str:
    header = (
        f"# Outputs of kinematics_node (description: {arm}) for {arm}.yaml published repeatedly\n"
        f"# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.\n"
        f"# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.\n"
    )
    return header + _dump(expected_document(arm))


def files() -> dict[Path, str]:
    out: dict[Path, str] = {}
    for arm in EXAMPLES:
        out[OUT_DIR / f"{arm}.yaml"] = message_text(arm)
        out[OUT_DIR / f"{arm}.expected.yaml"] = expected_text(arm)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with the files on disk")
    args = parser.parse_args(argv)
    stale = []
    for path, text in files().items():
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(path.name)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    if stale:
        print("stale msg_examples (run test/generate_msg_examples.py): " + ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
