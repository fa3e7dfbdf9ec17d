from setuptools import find_packages, setup

package_name = 'robot_sim_py'
executables = {'sim_node': 'robot_sim_py.sim_node:main'}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('lib/' + package_name, ['lib_wrappers/' + exe for exe in executables]),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='robot control team',
    maintainer_email='dev@example.com',
    description='MuJoCo simulated-hardware node for the robot control suite.',
    license='Apache-2.0',
    entry_points={'console_scripts': [f'{k} = {v}' for k, v in executables.items()]},
)
