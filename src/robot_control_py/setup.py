import glob
import os

from setuptools import find_packages, setup

package_name = 'robot_control_py'
# Executable -> entry point; each also gets a wrapper in lib/<package>/ for `ros2 run`.
executables = {
    'joint_pid_controller': 'robot_control_py.nodes.joint_pid_controller:main',
    'computed_torque_controller': 'robot_control_py.nodes.computed_torque_controller:main',
    'task_space_controller': 'robot_control_py.nodes.task_space_controller:main',
    'hybrid_force_controller': 'robot_control_py.nodes.hybrid_force_controller:main',
    'impedance_controller': 'robot_control_py.nodes.impedance_controller:main',
    'trajectory_generator': 'robot_control_py.nodes.trajectory_generator:main',
}
executables = {k: v for k, v in executables.items()
               if os.path.exists(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                              *v.split(':')[0].split('.')) + '.py')}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', sorted(glob.glob('scenarios/*.yaml'))),
        ('lib/' + package_name, ['lib_wrappers/' + exe for exe in executables]),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='robot control team',
    maintainer_email='dev@example.com',
    description='Manipulator controllers, trajectory generator and pure control laws.',
    license='Apache-2.0',
    entry_points={'console_scripts': [f'{k} = {v}' for k, v in executables.items()]},
)
