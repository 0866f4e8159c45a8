from glob import glob

from setuptools import Extension, find_packages, setup

package_name = 'manip_kinematics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # layout.h: the output offsets, which kernel.OutputLayout reads when the kernel is not built
    package_data={package_name: ['py.typed', 'compiled/layout.h']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/robots', glob('config/robots/*.yaml')),
        ('share/' + package_name + '/msg_examples', glob('msg_examples/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    # offline: the bag tools; fleet: Parquet output and process_fleet on a Dask cluster (the live
    # node needs neither; the tools import them through tools.common.require).
    extras_require={
        'offline': ['rosbags', 'matplotlib'],
        'fleet': ['rosbags', 'matplotlib', 'pyarrow', 'dask[distributed]'],
    },
    # The compiled per-sample kernel (manip_kinematics/compiled/kernel.py): optional, so a machine
    # without a C compiler or Python headers still builds the package, which then runs the numpy
    # path.
    # One C file per algorithm (manip_kinematics/compiled/kernel.h lists them).
    ext_modules=[
        Extension('manip_kinematics.compiled._kernel',
                  sorted(glob('manip_kinematics/compiled/*.c')),
                  include_dirs=['manip_kinematics/compiled'],
                  depends=sorted(glob('manip_kinematics/compiled/*.h')),
                  optional=True)
    ],
    zip_safe=False,
    maintainer='manip_kinematics maintainers',
    maintainer_email='maintainers@manip-kinematics.org',
    description='Gripper kinematics and joint reactions of serial manipulators from JointState.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'kinematics_node = manip_kinematics.ros.node:main',
            'kinematics_lifecycle_node = manip_kinematics.ros.lifecycle_node:main',
            'joint_state_demo = manip_kinematics.ros.demo:main',
            'process_bag = manip_kinematics.tools.process_bag:main',
            'process_fleet = manip_kinematics.tools.process_fleet:main',
            'trajectory_loads = manip_kinematics.tools.trajectory_loads:main',
            'record_outputs = manip_kinematics.tools.record:main',
            'urdf_to_yaml = manip_kinematics.tools.urdf_to_yaml:main',
            'identify_payload = manip_kinematics.tools.identify_payload:main',
            'identify_dynamics = manip_kinematics.tools.identify_dynamics:main',
            'propose_excitation = manip_kinematics.tools.propose_excitation:main',
            'propose_payload_poses = manip_kinematics.tools.propose_payload_poses:main',
        ],
    },
)
