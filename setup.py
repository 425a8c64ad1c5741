import os
from glob import glob
import runpy

from setuptools import find_packages, setup

package_name = 'slungload_ros'

# One console_script per node (what `ros2 run slungload_ros <node>` starts), plus the
# `slungload` tool that stands in for the ros2 CLI on a pip-only machine. The node list is
# slungload_ros/core/registry.py, read as a file: a colcon build runs this before the
# package's dependencies can be imported.
HERE = os.path.dirname(os.path.abspath(__file__))
NODES = {name: spec['entry'] for name, spec in runpy.run_path(
    os.path.join(HERE, package_name, 'core', 'registry.py'))['NODES'].items()}


def _existing_nodes():
    # A node is only exported once its module exists, so a partial checkout still installs.
    out = []
    for exe, target in NODES.items():
        module = target.split(':')[0].replace('.', os.sep) + '.py'
        if os.path.exists(os.path.join(HERE, module)):
            out.append(f'{exe} = {target}')
    return out


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         glob('config/*.yaml') + glob('config/*.csv') + glob('config/*.xml')),
        ('share/' + package_name + '/msg_docs', glob('msg_docs/*.md')),
        ('share/' + package_name + '/scripts', glob('scripts/*.sh')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
    ],
    package_data={package_name: ['data/*.csv', 'data/*.yaml', 'params/schema/*.yaml']},
    install_requires=[
        'setuptools',
        'numpy',
        'scipy',
        'proxsuite',
        # The trajectory planner and the LTV MPC (Ipopt comes in the wheel); imported by them
        # only, so the other controllers run without it.
        'casadi',
        'pymavlink',
        'pyyaml',
        'matplotlib',
        'rosbags',
    ],
    extras_require={
        'test': ['pytest', 'flake8', 'natnetsdk'],
        'bench': ['osqp', 'daqp', 'py-spy'],
    },
    zip_safe=True,
    maintainer='slungload_ros developers',
    maintainer_email='dev@slungload.example',
    description='Swing-free slung-load transport with a quadrotor: ROS 2 nodes, MPC, simulator.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['slungload = slungload_ros.tools.cli:main'] + _existing_nodes(),
    },
)
