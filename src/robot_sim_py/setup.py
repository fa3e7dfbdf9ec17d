import importlib
import os
import sys

from setuptools import find_packages, setup

package_name = 'robot_sim_py'
# The node registry (robot_control_py/registry.py), from the source tree: setup.py needs
# nothing installed. It gives the ament index, package.xml, the executables and their
# lib/<package>/ wrappers for `ros2 run`.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..',
                                'robot_control_py'))
registry = importlib.import_module('robot_control_py.registry')

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='robot control team',
    maintainer_email='dev@example.com',
    description='MuJoCo simulated-hardware node for the robot control suite.',
    license='Apache-2.0',
    **registry.ament_layout(package_name),
)
