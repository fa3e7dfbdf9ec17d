"""The suite's nodes, each defined once: node name, package, executable, class, entry point.

Everything that lists or starts the nodes reads this table: both ``setup.py`` files (console
scripts and the ``lib/<package>/`` wrappers that ``ros2 run`` starts), the launcher, the
benchmarks and the parameter reference. The names themselves come from
:mod:`robot_control_py.names`. Pure: no rclpy or numpy is imported here, so ``setup.py``
can load this file from the source tree with nothing installed.
"""

from dataclasses import dataclass
import importlib
import os
import sys

from robot_control_py import names


@dataclass(frozen=True)
class NodeEntry:
    """One node of the suite.

    Attributes
    ----------
    name : str
        Default node name (``/<name>``).
    package : str
        ROS package (``ros2 run <package> <executable>``).
    executable : str
        Executable name; also the console script's name.
    node_class : str
        ``module:Class`` of the rclpy node.
    """

    name: str
    package: str
    executable: str
    node_class: str

    @property
    def module(self):
        """Dotted path of the node's module (what ``python -m`` runs)."""
        return self.node_class.split(':')[0]

    @property
    def class_name(self):
        return self.node_class.split(':')[1]

    @property
    def entry_point(self):
        """``module:main``, the console script's target."""
        return f'{self.module}:main'

    @property
    def console_script(self):
        """The ``console_scripts`` line of ``setup.py``."""
        return f'{self.executable} = {self.entry_point}'

    def load(self):
        """Import the module and return the node class."""
        return getattr(importlib.import_module(self.module), self.class_name)

    def installed_path(self, prefix=sys.prefix):
        """``<prefix>/lib/<package>/<executable>`` (what ``ros2 run`` starts)."""
        return os.path.join(prefix, 'lib', self.package, self.executable)

    def is_installed(self, prefix=sys.prefix):
        return os.access(self.installed_path(prefix), os.X_OK)


def _control_node(name, class_name):
    """A node of robot_control_py: executable and module ``robot_control_py.nodes.<name>``."""
    return NodeEntry(name, names.CONTROL_PACKAGE, name,
                     f'robot_control_py.nodes.{name}:{class_name}')


#: Every node: the sim, the five controllers (in the tour's order), the trajectory generator.
NODES = (
    NodeEntry(names.SIM_NODE, names.SIM_PACKAGE, names.SIM_EXECUTABLE,
              'robot_sim_py.sim_node:SimNode'),
    _control_node(names.JOINT_PID, 'JointPidController'),
    _control_node(names.COMPUTED_TORQUE, 'ComputedTorqueController'),
    _control_node(names.TASK_SPACE, 'TaskSpaceController'),
    _control_node(names.HYBRID_FORCE, 'HybridForceController'),
    _control_node(names.IMPEDANCE, 'ImpedanceController'),
    _control_node(names.TRAJECTORY, 'TrajectoryGenerator'),
)

#: node name -> entry.
BY_NAME = {e.name: e for e in NODES}


def node(name):
    """The entry of node ``name``; KeyError names the known nodes."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown node '{name}'; nodes: {', '.join(BY_NAME)}") from None


def package_nodes(package):
    """The entries of one ROS package, in registry order."""
    return [e for e in NODES if e.package == package]


def ament_layout(package, extra_data_files=()):
    """``setup()`` options that give ``package`` the layout ``ros2 run`` expects.

    The ament index marker, ``share/<package>/package.xml``, one ``lib/<package>/`` wrapper per
    executable (each execs its console script) and the console scripts themselves.

    Parameters
    ----------
    package : str
    extra_data_files : sequence of (str, list of str)
        More ``data_files`` entries (e.g. the scenarios).

    Returns
    -------
    dict
        ``data_files`` and ``entry_points``.
    """
    nodes = package_nodes(package)
    data_files = [('share/ament_index/resource_index/packages', ['resource/' + package]),
                  ('share/' + package, ['package.xml']), *extra_data_files,
                  ('lib/' + package, ['lib_wrappers/' + n.executable for n in nodes])]
    return {'data_files': data_files,
            'entry_points': {'console_scripts': [n.console_script for n in nodes]}}
