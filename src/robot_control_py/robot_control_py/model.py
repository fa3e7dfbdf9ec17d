"""Robot models: the one place that loads robots.

Each robot comes from its example-robot-data URDF. Pinocchio reads the URDF; the
MuJoCo model is then built from that Pinocchio model with MjSpec (bodies from the
joint placements, inertias from the Pinocchio model, hinge joints, torque motors),
so that both simulators share one source and agree on M(q) and h(q, dq).

Frames: the world frame is the robot's base frame (z up, gravity -z). The
end-effector (EE) frame and the force-torque sensor (flange) frame are named per
robot in ``ROBOTS``.
"""

from dataclasses import dataclass, field
import glob
import os
from typing import Dict, Optional, Tuple

import numpy as np
import pinocchio as pin

from robot_control_py import names


@dataclass(frozen=True)
class RobotSpec:
    """What the project adds to a URDF to make it a controllable robot.

    Attributes
    ----------
    urdf : str
        Path below example-robot-data's ``robots/`` folder.
    locked_joints : dict
        Joint name -> locked position (m or rad); removed from the model.
    flange_frame : str
        URDF frame of the force-torque sensor; everything beyond it is the tool.
    ee_frame : str
        URDF frame of the end effector (task-space control point).
    home : tuple of float
        Home configuration, rad.
    effort_limit : tuple of float or None
        Overrides the URDF effort limits where the URDF has none (N m).
    contact_radius : float
        Radius of the contact sphere at the end effector, m.
    extra_frames : dict
        Frame name -> (parent frame, xyz offset) added where the URDF has no frame.
    """

    urdf: str
    flange_frame: str
    ee_frame: str
    home: Tuple[float, ...]
    locked_joints: Dict[str, float] = field(default_factory=dict)
    effort_limit: Optional[Tuple[float, ...]] = None
    contact_radius: float = 0.01
    extra_frames: Dict[str, Tuple[str, Tuple[float, float, float]]] = field(
        default_factory=dict)


ROBOTS = {
    'panda': RobotSpec(
        urdf='panda_description/urdf/panda.urdf',
        locked_joints={'panda_finger_joint1': 0.02, 'panda_finger_joint2': 0.02},
        flange_frame='panda_link8',
        ee_frame='panda_hand_tcp',
        home=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    ),
    'ur5': RobotSpec(
        urdf='ur_description/urdf/ur5_robot.urdf',
        flange_frame='tool0',
        ee_frame='tool0',
        home=(0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
        contact_radius=0.02,
    ),
    'double_pendulum': RobotSpec(
        urdf='double_pendulum_description/urdf/double_pendulum.urdf',
        flange_frame='tip',
        ee_frame='tip',
        home=(0.3, 0.3),
        effort_limit=(5.0, 5.0),
        extra_frames={'tip': ('link2', (0.0, 0.0, 0.2))},
    ),
}


def robot_names():
    """Return the names of the robots that ``load_robot`` knows."""
    return tuple(ROBOTS)


def example_robot_data_dir():
    """Return the ``robots/`` folder of the installed example-robot-data package.

    Raises
    ------
    FileNotFoundError
        If example-robot-data is not installed in this Python environment.
    """
    import sysconfig
    roots = {sysconfig.get_paths()['purelib'], sysconfig.get_paths()['platlib']}
    for root in roots:
        hits = glob.glob(os.path.join(root, 'cmeel.prefix', 'share', 'example-robot-data',
                                      'robots'))
        if hits:
            return hits[0]
    raise FileNotFoundError(
        'example-robot-data is not installed; run the README set-up command '
        '(scripts/setup.sh) to create the virtual environment.')


@dataclass
class Robot:
    """A loaded robot: the reduced Pinocchio model plus the facts both sims share.

    Attributes
    ----------
    name : str
    model : pinocchio.Model
        Reduced model (locked joints removed), nq == nv == n.
    joint_names : tuple of str, length n
    lower, upper : ndarray, shape (n,)
        Position limits, rad (-inf/inf where the URDF has none).
    velocity_limit : ndarray, shape (n,)
        rad/s (inf where the URDF has none).
    effort_limit : ndarray, shape (n,)
        N m.
    damping : ndarray, shape (n,)
        Viscous joint friction from the URDF, N m s/rad.
    home : ndarray, shape (n,)
    ee_frame, flange_frame : str
    ee_frame_id, flange_frame_id : int
    spec : RobotSpec
    tool_frames : frozenset of str
        Frames beyond the flange (their inertia is the tool's).
    """

    name: str
    model: pin.Model
    joint_names: tuple
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    damping: np.ndarray
    home: np.ndarray
    ee_frame: str
    flange_frame: str
    ee_frame_id: int
    flange_frame_id: int
    spec: RobotSpec
    tool_frames: frozenset = frozenset()

    @property
    def n(self):
        """Number of actuated joints."""
        return self.model.nv

    def tool_inertia(self):
        """Inertia of everything rigidly attached beyond the flange.

        Returns
        -------
        pinocchio.Inertia
            Expressed in the flange frame.
        """
        flange = self.model.frames[self.flange_frame_id]
        total = pin.Inertia.Zero()
        for f in self.model.frames:
            if f.name in self.tool_frames and f.parentJoint == flange.parentJoint:
                total += f.placement.act(f.inertia)
        return flange.placement.actInv(total)


def load_robot(name='panda', mass_scale=1.0):
    """Load a robot into Pinocchio.

    Parameters
    ----------
    name : str
        One of ``robot_names()``.
    mass_scale : float
        Scales every link's mass and rotational inertia (controller model error).
        1.0 gives the exact model; the sim always uses 1.0.

    Returns
    -------
    Robot
    """
    if name not in ROBOTS:
        raise ValueError(f"unknown robot '{name}': choose one of {', '.join(ROBOTS)}")
    if not (np.isfinite(mass_scale) and mass_scale > 0.0):
        raise ValueError(f'mass_scale must be a positive number, got {mass_scale}')
    spec = ROBOTS[name]
    full = pin.buildModelFromUrdf(os.path.join(example_robot_data_dir(), spec.urdf))
    tool_frames = _descendant_frames(full, spec.flange_frame)
    if spec.locked_joints:
        q_lock = pin.neutral(full)
        lock_ids = []
        for jname, value in spec.locked_joints.items():
            jid = full.getJointId(jname)
            q_lock[full.joints[jid].idx_q] = value
            lock_ids.append(jid)
        model = pin.buildReducedModel(full, lock_ids, q_lock)
    else:
        model = full
    for fname, (parent, xyz) in spec.extra_frames.items():
        pid = model.getFrameId(parent)
        pf = model.frames[pid]
        placement = pf.placement * pin.SE3(np.eye(3), np.array(xyz))
        model.addFrame(pin.Frame(fname, pf.parentJoint, pid, placement, pin.FrameType.OP_FRAME))
    if model.nq != model.nv:
        raise RuntimeError(f'{name}: only revolute/prismatic joints are supported')
    if mass_scale != 1.0:
        for j in range(1, model.njoints):
            i = model.inertias[j]
            model.inertias[j] = pin.Inertia(i.mass * mass_scale, i.lever,
                                            i.inertia * mass_scale)
    n = model.nv
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    unlimited = ~(upper > lower)
    lower[unlimited], upper[unlimited] = -np.inf, np.inf
    vel = np.array(model.velocityLimit, dtype=float)
    vel[vel <= 0.0] = np.inf
    effort = (np.array(spec.effort_limit, dtype=float) if spec.effort_limit is not None
              else np.array(model.effortLimit, dtype=float))
    if effort.shape != (n,) or np.any(effort <= 0):
        raise RuntimeError(f'{name}: every joint needs a positive effort limit')
    home = np.array(spec.home, dtype=float)
    assert home.shape == (n,), f'{name}: home has {home.size} entries, model has {n} joints'
    return Robot(
        name=name, model=model, joint_names=tuple(model.names[1:]), lower=lower,
        upper=upper, velocity_limit=vel, effort_limit=effort,
        damping=np.array(model.damping, dtype=float), home=home,
        ee_frame=spec.ee_frame, flange_frame=spec.flange_frame,
        ee_frame_id=model.getFrameId(spec.ee_frame),
        flange_frame_id=model.getFrameId(spec.flange_frame), spec=spec,
        tool_frames=tool_frames)


def _descendant_frames(model, root):
    """Names of the frames below frame ``root`` (URDF tree of the full model)."""
    if not model.existFrame(root):
        return frozenset()
    rid = model.getFrameId(root)
    out = set()
    for i, f in enumerate(model.frames):
        j = i
        for _ in range(len(model.frames)):
            parent = model.frames[j].parentFrame
            if parent == rid:
                out.add(f.name)
                break
            if parent == j or parent == 0:
                break
            j = parent
    return frozenset(out)


class Dynamics:
    """Pinocchio-backed dynamics of one robot, with its own workspace.

    Every method takes joint vectors of shape (n,) and returns fresh arrays.
    Spatial quantities are at the EE frame origin in world-aligned axes
    (Pinocchio's LOCAL_WORLD_ALIGNED), ordered ``[linear; angular]``.

    Parameters
    ----------
    robot : Robot
    """

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.n = robot.n
        self.ee = robot.ee_frame_id
        self._damping = robot.damping.copy()
        self._lower = np.tril_indices(self.n, -1)

    def mass(self, q):
        """Joint-space mass matrix M(q), shape (n, n), kg m^2."""
        M = pin.crba(self.model, self.data, q).copy()
        # crba fills the upper triangle only.
        M[self._lower] = M.T[self._lower]
        return M

    def nle(self, q, dq):
        """Coriolis, centrifugal and gravity torques h(q, dq) = C dq + g, shape (n,)."""
        return pin.nonLinearEffects(self.model, self.data, q, dq).copy()

    def gravity(self, q):
        """Gravity torques g(q), shape (n,), N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def friction(self, dq):
        """Viscous joint friction b * dq from the URDF, shape (n,), N m."""
        return self._damping * dq

    def forward_dynamics(self, q, dq, tau):
        """Joint accelerations M^-1 (tau - h - b dq), shape (n,), rad/s^2."""
        return pin.aba(self.model, self.data, q, dq, tau - self.friction(dq)).copy()

    def ee_pose(self, q):
        """EE pose in the world frame as a pinocchio.SE3."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.ee])

    def jacobian(self, q):
        """EE Jacobian J(q), shape (6, n), LOCAL_WORLD_ALIGNED, [linear; angular]."""
        return pin.computeFrameJacobian(self.model, self.data, q, self.ee,
                                        pin.LOCAL_WORLD_ALIGNED).copy()

    def jdot_dq(self, q, dq):
        """Classical EE acceleration drift Jdot(q, dq) dq, shape (6,), [linear; angular]."""
        pin.forwardKinematics(self.model, self.data, q, dq, np.zeros(self.n))
        pin.updateFramePlacements(self.model, self.data)
        a = pin.getFrameClassicalAcceleration(self.model, self.data, self.ee,
                                              pin.LOCAL_WORLD_ALIGNED)
        return a.vector.copy()


def _quat_wxyz(R):
    q = pin.Quaternion(R)
    return np.array([q.w, q.x, q.y, q.z])


def _motion_axis(model, jid):
    """Axis of a 1-dof joint in its own frame: (kind, axis)."""
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    S = np.asarray(data.joints[jid].S).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.linalg.norm(ang) > 0.5:
        return 'hinge', ang / np.linalg.norm(ang)
    return 'slide', lin / np.linalg.norm(lin)


def build_mujoco_spec(robot, timestep=0.001, surface='none', surface_offset=0.0,
                      surface_friction=0.0):
    """Build the MuJoCo model of ``robot`` from its Pinocchio model.

    Parameters
    ----------
    robot : Robot
        From ``load_robot`` (mass_scale must be 1).
    timestep : float
        MuJoCo time step, s.
    surface : {'none', 'table', 'wall'}
        Optional rigid contact surface: 'table' is the plane z = surface_offset
        (normal +z); 'wall' is the plane x = surface_offset (normal -x, the robot
        pushes along +x).
    surface_offset : float
        Height of the table or x position of the wall, m (world frame).
    surface_friction : float
        Coulomb friction coefficient; 0 gives a frictionless surface.

    Returns
    -------
    mujoco.MjSpec
        Bodies are named after their URDF links; the tool beyond the flange is the
        body ``names.TOOL_BODY``, with sites ``names.FT_SITE`` (flange, where the
        force and torque sensors ``names.FT_FORCE`` and ``names.FT_TORQUE`` sit)
        and ``names.EE_SITE``; actuators are torque motors named after the joints.
    """
    import mujoco

    if surface not in names.SURFACES:
        raise ValueError(f"surface must be one of {names.SURFACES}, got '{surface}'")
    if not (timestep > 0.0):
        raise ValueError(f'timestep must be positive, got {timestep}')
    model = robot.model
    spec = mujoco.MjSpec()
    spec.modelname = robot.name
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    spec.compiler.degree = False
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = np.asarray(model.gravity.linear)
    flange = model.frames[robot.flange_frame_id]
    tool = robot.tool_inertia()
    bodies = {0: spec.worldbody}
    for jid in range(1, model.njoints):
        parent = bodies[model.parents[jid]]
        M = model.jointPlacements[jid]
        link = next(f.name for f in model.frames
                    if f.type == pin.FrameType.BODY and f.parentJoint == jid)
        body = parent.add_body(name=link, pos=M.translation, quat=_quat_wxyz(M.rotation))
        inertia = model.inertias[jid]
        if jid == flange.parentJoint:
            # The tool is a separate welded body so the flange sensor can measure it.
            inertia = pin.Inertia.FromDynamicParameters(
                inertia.toDynamicParameters()
                - flange.placement.act(tool).toDynamicParameters())
        _set_inertia(body, inertia)
        kind, axis = _motion_axis(model, jid)
        idx = jid - 1
        jtype = mujoco.mjtJoint.mjJNT_HINGE if kind == 'hinge' else mujoco.mjtJoint.mjJNT_SLIDE
        jnt = body.add_joint(name=robot.joint_names[idx], type=jtype, axis=axis,
                             damping=float(robot.damping[idx]))
        if np.isfinite(robot.lower[idx]):
            jnt.range = [robot.lower[idx], robot.upper[idx]]
            jnt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        act = spec.add_actuator(name=robot.joint_names[idx], target=robot.joint_names[idx],
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gainprm[0] = 1.0
        act.ctrlrange = [-robot.effort_limit[idx], robot.effort_limit[idx]]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        bodies[jid] = body
    wrist = bodies[flange.parentJoint]
    tool_body = wrist.add_body(name=names.TOOL_BODY, pos=flange.placement.translation,
                               quat=_quat_wxyz(flange.placement.rotation))
    _set_inertia(tool_body, tool)
    tool_body.add_site(name=names.FT_SITE, size=[0.005, 0.005, 0.005])
    ee_in_flange = flange.placement.actInv(model.frames[robot.ee_frame_id].placement)
    tool_body.add_site(name=names.EE_SITE, pos=ee_in_flange.translation,
                       quat=_quat_wxyz(ee_in_flange.rotation), size=[0.005, 0.005, 0.005])
    tool_body.add_geom(name=names.EE_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                       size=[robot.spec.contact_radius, 0, 0], pos=ee_in_flange.translation,
                       contype=1, conaffinity=1, condim=3 if surface_friction > 0 else 1,
                       friction=[surface_friction, 0.005, 0.0001], mass=0,
                       solref=[2 * timestep, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2])
    spec.add_sensor(name=names.FT_FORCE, type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=names.FT_SITE)
    spec.add_sensor(name=names.FT_TORQUE, type=mujoco.mjtSensor.mjSENS_TORQUE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=names.FT_SITE)
    if surface != 'none':
        half = 2.0
        if surface == 'table':
            pos, size = [0.0, 0.0, surface_offset - 0.05], [half, half, 0.05]
        else:
            pos, size = [surface_offset + 0.05, 0.0, 0.0], [0.05, half, half]
        spec.worldbody.add_geom(name=names.SURFACE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=pos, size=size, contype=1, conaffinity=1,
                                condim=3 if surface_friction > 0 else 1,
                                friction=[surface_friction, 0.005, 0.0001],
                                solref=[2 * timestep, 1.0],
                                solimp=[0.95, 0.99, 0.001, 0.5, 2])
    return spec


def _set_inertia(body, inertia):
    body.explicitinertial = True
    body.mass = max(float(inertia.mass), 0.0)
    if body.mass < 1e-12:
        # A massless welded body (a tool flange with nothing on it).
        body.mass, body.inertia = 0.0, [0.0, 0.0, 0.0]
        return
    body.ipos = np.asarray(inertia.lever)
    rot = np.asarray(inertia.inertia)
    body.fullinertia = [rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2]]


def build_mujoco(robot, **kwargs):
    """Compile the MuJoCo model of ``robot``; see ``build_mujoco_spec``.

    Returns
    -------
    mujoco.MjModel
    """
    return build_mujoco_spec(robot, **kwargs).compile()
