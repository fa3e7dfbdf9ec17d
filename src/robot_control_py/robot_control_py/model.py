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


def urdf_path(name):
    """Path of the URDF file robot ``name`` is built from (Pinocchio, MuJoCo, /robot_description).

    Raises
    ------
    ValueError
        If ``name`` is not one of ``robot_names()``.
    """
    if name not in ROBOTS:
        raise ValueError(f"unknown robot '{name}': choose one of {', '.join(ROBOTS)}")
    return os.path.join(example_robot_data_dir(), ROBOTS[name].urdf)


def urdf_text(name):
    """The URDF text of robot ``name``, exactly as in its file (what /robot_description says)."""
    with open(urdf_path(name), encoding='utf-8') as f:
        return f.read()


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
    full = pin.buildModelFromUrdf(urdf_path(name))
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


#: Default time constant of the end-effector contact (MuJoCo ``solref[0]``), s.
CONTACT_TIMECONST = 0.005
#: Default damping ratio of the end-effector contact (MuJoCo ``solref[1]``).
CONTACT_DAMPRATIO = 1.0
#: MuJoCo ``solimp`` of the end-effector contact: impedance 0.5 at first touch rising to 0.99
#: at 0.2 mm penetration, a contact that stiffens with load as a Hertzian one does (panda:
#: 2 N press it 0.024 mm in, 10 N 0.068 mm, about 1.5e5 N/m) and takes no force step at
#: touchdown (a damper at full impedance would push back 2 m_n v / timeconst at once).
CONTACT_SOLIMP = (0.5, 0.99, 0.0002, 0.5, 2.0)
#: Ways of simulating the surface's Coulomb friction (see ``build_mujoco_spec``).
FRICTION_MODELS = ('coulomb', 'mujoco')
#: Half-size of the surface (a box of this half-width and ``SURFACE_THICKNESS`` half-depth), m.
SURFACE_HALF_WIDTH = 2.0
SURFACE_THICKNESS = 0.05


def surface_plane(surface, surface_offset=0.0, surface_normal=None):
    """Plane of a contact surface: unit normal (out of the surface) and a point on it.

    Parameters
    ----------
    surface : {'none', 'table', 'wall', 'plane'}
        'table': the plane z = offset, normal +z. 'wall': the plane x = offset, normal -x
        (the robot pushes along +x). 'plane': the plane ``n . x = offset`` with
        ``n = surface_normal`` normalised (default +z, a table).
    surface_offset : float
        Table height, wall position (m), or ``n . x`` of the plane's points (m).
    surface_normal : array_like, shape (3,), optional
        World-frame normal of a 'plane', any non-zero length; it points out of the surface,
        towards the robot (the side the end effector touches). Ignored otherwise.

    Returns
    -------
    normal : ndarray, shape (3,) or None
        Unit normal, world frame (None for 'none').
    point : ndarray, shape (3,) or None
        The point of the plane nearest the world origin, m.
    """
    if surface not in names.SURFACES:
        raise ValueError(f"surface must be one of {names.SURFACES}, got '{surface}'")
    offset = float(surface_offset)
    if not np.isfinite(offset):
        raise ValueError(f'surface_offset must be finite, got {surface_offset}')
    if surface == 'none':
        return None, None
    if surface == 'table':
        n = np.array([0.0, 0.0, 1.0])
    elif surface == 'wall':
        n, offset = np.array([-1.0, 0.0, 0.0]), -offset
    else:
        n = np.array([0.0, 0.0, 1.0] if surface_normal is None else surface_normal,
                     dtype=float).reshape(-1)
        norm = np.linalg.norm(n) if n.shape == (3,) else 0.0
        if not (np.isfinite(norm) and norm > 1e-9):
            raise ValueError(f'surface_normal must be a finite non-zero 3-vector, '
                             f'got {surface_normal}')
        n = n / norm
    return n, offset * n


def _frame_with_z(n):
    """Rotation matrix whose third column is the unit vector ``n``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, n)
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(n, x), n))


def build_mujoco_spec(robot, timestep=0.001, surface='none', surface_offset=0.0,
                      surface_friction=0.0, surface_normal=None, contact_timeconst=None,
                      contact_dampratio=CONTACT_DAMPRATIO, friction_model='coulomb'):
    """Build the MuJoCo model of ``robot`` from its Pinocchio model.

    Parameters
    ----------
    robot : Robot
        From ``load_robot`` (mass_scale must be 1).
    timestep : float
        MuJoCo time step, s.
    surface : {'none', 'table', 'wall', 'plane'}
        Optional rigid contact surface, see ``surface_plane``: a box whose face is the
        plane, 4 m wide.
    surface_offset : float
        Table height, wall position or plane offset, m (world frame).
    surface_friction : float
        Coulomb friction coefficient mu (>= 0); 0 gives a frictionless surface.
    surface_normal : array_like, shape (3,), optional
        Normal of a 'plane' surface (world frame, pointing towards the robot).
    contact_timeconst : float, optional
        Time constant of the end-effector contact (MuJoCo ``solref[0]``), s, at least
        ``2 * timestep`` (MuJoCo's stability bound); default ``max(CONTACT_TIMECONST,
        2 * timestep)``. MuJoCo's contact is a spring-damper in the contact's own apparent
        mass (reference acceleration ``-b v - k r``, ``b = 2 / (d_max timeconst)``), blended
        with the free motion by the impedance ``CONTACT_SOLIMP``: it stiffens with load
        (panda: 0.068 mm at 10 N) and takes no force step at touchdown.
    contact_dampratio : float
        Damping ratio of the contact (``solref[1]``, > 0; 1 = critical, no bounce).
    friction_model : {'coulomb', 'mujoco'}
        'coulomb' (default): MuJoCo resolves the normal contact only (``condim`` 1) and
        ``robot_sim_py.sim_core.SimCore`` applies Coulomb friction at the contact point each
        step (``surface_friction`` is stored as the surface geom's sliding friction for it).
        'mujoco': MuJoCo's own convex friction (``condim`` 3, pyramidal cone), which makes a
        sliding end effector hop off the surface (docs/sim.md, contact model).

    Returns
    -------
    mujoco.MjSpec
        Bodies are named after their URDF links; the tool beyond the flange is the
        body ``names.TOOL_BODY``, with sites ``names.FT_SITE`` (flange, where the
        force and torque sensors ``names.FT_FORCE`` and ``names.FT_TORQUE`` sit)
        and ``names.EE_SITE`` and the contact sphere ``names.EE_GEOM`` (radius
        ``robot.spec.contact_radius``, centred on the EE point, massless: the tool's
        inertia is the body's); the surface is the geom ``names.SURFACE_GEOM``; actuators
        are torque motors named after the joints.
    """
    import mujoco

    normal, point = surface_plane(surface, surface_offset, surface_normal)
    if not (timestep > 0.0):
        raise ValueError(f'timestep must be positive, got {timestep}')
    if not (np.isfinite(surface_friction) and surface_friction >= 0.0):
        raise ValueError(f'surface_friction must be >= 0, got {surface_friction}')
    if contact_timeconst is None:
        contact_timeconst = max(CONTACT_TIMECONST, 2.0 * timestep)
    if not (np.isfinite(contact_timeconst) and contact_timeconst >= 2.0 * timestep * 0.999):
        raise ValueError(f'contact_timeconst must be at least 2 * timestep = {2 * timestep:g} '
                         f's (MuJoCo stability), got {contact_timeconst}')
    if not (np.isfinite(contact_dampratio) and contact_dampratio > 0.0):
        raise ValueError(f'contact_dampratio must be positive, got {contact_dampratio}')
    if friction_model not in FRICTION_MODELS:
        raise ValueError(f"friction_model must be one of {FRICTION_MODELS}, "
                         f"got '{friction_model}'")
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
    # Both geoms carry the same contact parameters (MuJoCo mixes those of the pair).
    native = friction_model == 'mujoco' and surface_friction > 0.0
    contact = dict(contype=1, conaffinity=1, condim=3 if native else 1,
                   friction=[surface_friction, 0.0, 0.0],
                   solref=[contact_timeconst, contact_dampratio], solimp=list(CONTACT_SOLIMP))
    tool_body.add_geom(name=names.EE_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                       size=[robot.spec.contact_radius, 0, 0], pos=ee_in_flange.translation,
                       mass=0, **contact)
    spec.add_sensor(name=names.FT_FORCE, type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=names.FT_SITE)
    spec.add_sensor(name=names.FT_TORQUE, type=mujoco.mjtSensor.mjSENS_TORQUE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=names.FT_SITE)
    if normal is not None:
        # A box whose +z face is the plane: its centre lies half a thickness below it.
        R = _frame_with_z(normal)
        spec.worldbody.add_geom(name=names.SURFACE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=point - SURFACE_THICKNESS * normal, quat=_quat_wxyz(R),
                                size=[SURFACE_HALF_WIDTH, SURFACE_HALF_WIDTH,
                                      SURFACE_THICKNESS], **contact)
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


def inertia_bounds(robot, samples=200, seed=0):
    """Per-joint extremes of the inertia and gravity over the workspace.

    The diagonal of ``M(q)`` plus the rotor inertia (armature) and ``|g(q)|`` at home and at
    ``samples`` random configurations in the joint range (continuous joints: [-pi, pi]).

    Returns
    -------
    m_min, m_max, g_max : ndarray, shape (n,)
        kg m^2, kg m^2, N m.
    """
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    m_min, m_max, g_max = np.full(robot.n, np.inf), np.zeros(robot.n), np.zeros(robot.n)
    for q in [robot.home] + list(rng.uniform(lo, hi, size=(samples, robot.n))):
        m = np.diag(pin.crba(model, data, q)) + model.armature
        m_min, m_max = np.minimum(m_min, m), np.maximum(m_max, m)
        g_max = np.maximum(g_max, np.abs(pin.computeGeneralizedGravity(model, data, q)))
    return m_min, m_max, g_max
