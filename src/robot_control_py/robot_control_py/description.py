"""The robot's kinematic tree from its URDF: what robot_state_publisher computes, without ROS.

``KinematicTree`` reads a URDF (links, joints, origins, axes) once and then gives, for the
joint positions of a state, the transform of every moving joint from its parent link to its
child link, as robot_state_publisher publishes them on ``/tf``; the fixed joints (and the
joints the model locks) are constant transforms for ``/tf_static``. ``robot_tree`` builds it
for a loaded robot from the same URDF file Pinocchio and MuJoCo are built from
(``model.urdf_path``), with the frames the suite adds: ``world`` above the root link (the
sim's world frame is the robot's base frame), the ``RobotSpec.extra_frames`` and the force
sensor frame ``names.FT_FRAME`` on the flange.

Conventions (URDF, REP 103): a joint's ``origin`` (``xyz``, ``rpy`` = ``Rz(y) Ry(p) Rx(r)``)
places the joint frame in the parent link's frame; the child link frame is the joint frame
moved by the joint: a rotation ``q`` (rad) about ``axis`` (revolute, continuous) or a
translation ``q axis`` (m, prismatic). Transforms map child coordinates to parent
coordinates; quaternions are ``[x, y, z, w]`` (geometry_msgs order).
"""

from dataclasses import dataclass
import math
import xml.etree.ElementTree as ET

import numpy as np

from robot_control_py import names
from robot_control_py.model import urdf_text
from robot_control_py.spatial import matrix_quaternion, quaternion_matrix, rpy_matrix

#: URDF joint types that move with one coordinate.
MOVING_TYPES = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class Transform:
    """A rigid transform from frame ``parent`` to frame ``child``.

    Attributes
    ----------
    parent, child : str
        Frame ids (URDF link names, or a frame the suite adds).
    translation : ndarray, shape (3,)
        Origin of ``child`` in ``parent``, m.
    rotation : ndarray, shape (4,)
        Unit quaternion ``[x, y, z, w]`` of ``child``'s axes in ``parent``.
    joint : str
        The URDF joint it comes from ('' for an added frame).
    """

    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray
    joint: str = ''


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF (origin and axis in the parent link's frame)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray


def _vector(element, attr, default):
    if element is None or element.get(attr) is None:
        return np.array(default, dtype=float)
    v = np.array([float(x) for x in element.get(attr).split()])
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"URDF: {attr}='{element.get(attr)}' is not 3 finite numbers")
    return v


def parse_urdf(text):
    """Links and joints of a URDF.

    Parameters
    ----------
    text : str
        The URDF XML.

    Returns
    -------
    robot_name : str
    links : tuple of str
        Link names, in file order.
    joints : tuple of UrdfJoint
        In file order.

    Raises
    ------
    ValueError
        If the text is not a URDF ``<robot>`` or a joint lacks its parent or child.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f'not valid XML: {e}') from None
    if root.tag != 'robot':
        raise ValueError(f"not a URDF: the root element is <{root.tag}>, not <robot>")
    links = tuple(link.get('name') for link in root.findall('link'))
    joints = []
    for j in root.findall('joint'):
        parent, child = j.find('parent'), j.find('child')
        if parent is None or child is None:
            raise ValueError(f"URDF joint '{j.get('name')}' needs a parent and a child link")
        axis = _vector(j.find('axis'), 'xyz', (1.0, 0.0, 0.0))
        norm = float(np.linalg.norm(axis))
        if j.get('type') in MOVING_TYPES and not norm > 1e-12:
            raise ValueError(f"URDF joint '{j.get('name')}': zero axis")
        origin = j.find('origin')
        joints.append(UrdfJoint(
            name=j.get('name'), type=j.get('type'), parent=parent.get('link'),
            child=child.get('link'), xyz=_vector(origin, 'xyz', (0.0, 0.0, 0.0)),
            rpy=_vector(origin, 'rpy', (0.0, 0.0, 0.0)), axis=axis / max(norm, 1e-300)))
    return root.get('name', ''), links, tuple(joints)


def _joint_plan(joint):
    """What moving ``joint`` needs, as plain floats: origin, origin quaternion, axis in the
    joint frame, axis in the parent frame, and its kind (revolute, prismatic or fixed)."""
    R = rpy_matrix(joint.rpy)
    kind = ('fixed' if joint.type == 'fixed' else
            'prismatic' if joint.type == 'prismatic' else 'revolute')
    return (tuple(joint.xyz.tolist()), tuple(matrix_quaternion(R).tolist()),
            tuple(joint.axis.tolist()), tuple((R @ joint.axis).tolist()), kind)


def _move(plan, v):
    """``(x, y, z, qx, qy, qz, qw)`` of a joint of ``_joint_plan`` at position ``v``."""
    (tx, ty, tz), (x0, y0, z0, w0), (ux, uy, uz), (px, py, pz), kind = plan
    if kind == 'revolute':
        s, c = math.sin(0.5 * v), math.cos(0.5 * v)
        bx, by, bz = ux * s, uy * s, uz * s
        # the origin's quaternion times the joint's rotation (Hamilton product)
        return (tx, ty, tz,
                w0 * bx + x0 * c + y0 * bz - z0 * by,
                w0 * by - x0 * bz + y0 * c + z0 * bx,
                w0 * bz + x0 * by - y0 * bx + z0 * c,
                w0 * c - x0 * bx - y0 * by - z0 * bz)
    if kind == 'prismatic':
        return (tx + v * px, ty + v * py, tz + v * pz, x0, y0, z0, w0)
    return (tx, ty, tz, x0, y0, z0, w0)


class KinematicTree:
    """The transforms of a URDF's joints for given joint positions (robot_state_publisher).

    Parameters
    ----------
    urdf : str
        URDF text.
    joint_names : sequence of str
        The joints whose positions ``moving(q)`` is given, in the order of ``q``.
    locked : dict, optional
        Joint name -> position (m or rad) of moving URDF joints the model locks: they are
        constant, published with the fixed joints.
    extra : sequence of Transform, optional
        Frames added to the tree (each ``parent`` must be a frame of it).
    world_frame : str, optional
        A frame above the root link (identity transform), unless the root link has that name.

    Attributes
    ----------
    robot_name : str
        The URDF's ``<robot name>``.
    root : str
        The top frame (``world_frame`` when given, else the URDF's root link).
    links : tuple of str
        The URDF's links.
    static : tuple of Transform
        Constant transforms: fixed joints, locked joints, the added frames, world -> root.
    joints : tuple of str
        The moving joints, in ``joint_names`` order; ``parents[i]`` and ``children[i]``
        are the links joint ``i`` connects.

    Raises
    ------
    ValueError
        If the URDF is not a tree with one root, a joint type is not supported (floating,
        planar), or a moving joint is neither in ``joint_names`` nor locked.
    """

    def __init__(self, urdf, joint_names, locked=None, extra=(), world_frame=None):
        self.robot_name, self.links, urdf_joints = parse_urdf(urdf)
        locked = dict(locked or {})
        joint_names = list(joint_names)
        children = [j.child for j in urdf_joints]
        roots = [link for link in self.links if link not in children]
        if len(roots) != 1 or len(set(children)) != len(children):
            raise ValueError(f'URDF {self.robot_name!r} is not a tree with one root link '
                             f'(roots: {roots})')
        self.root = roots[0]
        static, moving = [], {}
        for j in urdf_joints:
            if j.type == 'fixed' or j.name in locked:
                m = _move(_joint_plan(j), float(locked.get(j.name, 0.0)))
                static.append(Transform(j.parent, j.child, np.array(m[:3]), np.array(m[3:]),
                                        joint=j.name))
            elif j.type in MOVING_TYPES:
                moving[j.name] = j
            else:
                raise ValueError(f"URDF joint '{j.name}': type '{j.type}' is not supported")
        missing = [name for name in moving if name not in joint_names]
        if missing:
            raise ValueError(f'moving joints without a position: {missing} (neither in '
                             f'{joint_names} nor locked)')
        order = [name for name in joint_names if name in moving]
        self.joints = tuple(order)
        self.parents = tuple(moving[name].parent for name in order)
        self.children = tuple(moving[name].child for name in order)
        # Plain floats: a Python loop over 7 joints is ten times faster than numpy on
        # arrays this small.
        self._plan = [(joint_names.index(name), _joint_plan(moving[name])) for name in order]
        if world_frame and world_frame != self.root:
            static.append(Transform(world_frame, self.root, np.zeros(3),
                                    np.array([0.0, 0.0, 0.0, 1.0])))
            self.root = world_frame
        frames = {self.root, *self.links, *(t.child for t in static)}
        for t in extra:
            if t.parent not in frames:
                raise ValueError(f"added frame '{t.child}': parent '{t.parent}' is not a frame "
                                 f'of {self.robot_name!r}')
            static.append(t)
            frames.add(t.child)
        self.static = tuple(static)

    def moving(self, q):
        """Transforms of the moving joints for joint positions ``q`` (the /tf of a state).

        Parameters
        ----------
        q : sequence of float, length len(joint_names)
            rad (revolute) or m (prismatic), in ``joint_names`` order (a list is fastest).

        Returns
        -------
        list of tuple
            ``(x, y, z, qx, qy, qz, qw)`` per joint of ``joints``: the child link's origin in
            its parent link (m) and the unit quaternion of its axes, as Python floats.
        """
        return [_move(plan, float(q[i])) for i, plan in self._plan]

    def transforms(self, q):
        """Every transform of the tree for ``q``: the static ones, then the moving ones."""
        moved = [Transform(a, b, np.array(m[:3]), np.array(m[3:]), joint=j) for a, b, j, m
                 in zip(self.parents, self.children, self.joints, self.moving(q))]
        return list(self.static) + moved

    def poses(self, q):
        """Pose of every frame in the top frame ``root``.

        Returns
        -------
        dict
            Frame -> ``(position (3,), rotation matrix (3, 3))``, m, root frame.
        """
        edges = {t.child: t for t in self.transforms(q)}
        out = {self.root: (np.zeros(3), np.eye(3))}

        def pose(frame):
            if frame not in out:
                t = edges[frame]
                p, R = pose(t.parent)
                out[frame] = (p + R @ t.translation, R @ quaternion_matrix(t.rotation))
            return out[frame]
        for frame in edges:
            pose(frame)
        return out


def robot_tree(robot):
    """The ``KinematicTree`` of a loaded robot, the frames the suite adds included.

    Parameters
    ----------
    robot : robot_control_py.model.Robot

    Returns
    -------
    KinematicTree
        Moving joints in ``robot.joint_names`` order; static: the URDF's fixed joints, its
        locked joints at their locked positions (``RobotSpec.locked_joints``), ``world`` ->
        root link (the sim's world frame is the robot's base frame), the
        ``RobotSpec.extra_frames`` and ``names.FT_FRAME`` at the flange (the force sensor's
        frame, that of /ft_sensor/wrench).
    """
    identity = np.array([0.0, 0.0, 0.0, 1.0])
    extra = [Transform(parent, child, np.array(xyz, dtype=float), identity)
             for child, (parent, xyz) in robot.spec.extra_frames.items()]
    extra.append(Transform(robot.flange_frame, names.FT_FRAME, np.zeros(3), identity))
    return KinematicTree(urdf_text(robot.name), robot.joint_names,
                         locked=robot.spec.locked_joints, extra=extra,
                         world_frame=names.WORLD_FRAME)
