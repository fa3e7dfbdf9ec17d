"""Guarded touchdown and lift-off around a force, hybrid or impedance law (pure numpy).

``ContactTransitions(inner, ...)`` is a ``ControlLaw`` that wraps ``HybridMotionForce``,
``ForceControl``, ``CartesianImpedance`` or ``CartesianSpringDamper`` and changes only the
reference (and, while approaching, the force feedback) that the inner law sees, so that an
axis goes from motion to force control and back the way a force-control engineer would do it
on a real arm (seed 002, MR 11.5-11.6: force control needs something to push against, and
velocity damping in the force loop where there is nothing):

1. **Approach** (guarded move): when the reference first asks for force (a ``motion_axes``
   entry of a translation is False and ``F_d`` pushes along the force directions), the push
   direction is ``d = S F_d / |S F_d|``, with ``S`` the projector onto the force directions:
   ``n n^T`` for a known surface normal ``n`` (``normal``, or the hybrid law's fixed
   ``constraint``), else the reference's force axes. The end effector moves along ``d`` at
   ``approach_speed`` from where it is, under motion control on every axis (the hybrid law,
   with its fixed constraint switched off out of contact, and the impedance laws: the
   set-point moves), or, for ``ForceControl``, which cannot move, by the damped drift
   ``F = K_damp_d v_a d`` with the force feedback off (MR 11.5: ``K_damp V`` balances it).
2. **Touchdown**: when the measured force along ``d`` reaches ``contact_threshold``, the axis
   goes to force control and the force set-point ramps (quintic, zero slope at both ends)
   from the measured force to the reference's ``F_d`` over ``force_ramp_in`` seconds; the
   inner law's velocity damping ``K_damp`` damps the force loop. An impedance law presses by
   its set-point: ``p_d . d = s_c + f / K_d`` (``s_c``: where the contact was made, ``K_d``
   its stiffness along ``d``), the standard way to push with an impedance controller.
   A hybrid law with a surface normal gets the natural constraint ``A = [n^T 0]`` in contact
   (``HybridMotionForce.set_constraint``; MR 11.6, the constraint of the surface).
3. **Lift-off**: when the reference hands the axis back to motion control, the force is first
   ramped out (quintic to zero over ``force_ramp_out``, the axis still force-controlled), then
   motion control takes over with its set-point along ``d`` at the measured position, and it
   never goes deeper along ``d`` than that (``p_d . d <= s_hold``) until the reference itself
   leaves the surface: nothing pushes into the surface at hand-back.

Safety: an approach that travels ``max_approach_distance`` without contact stops and holds
there (phase 'missed') until the reference leaves force control; a contact lost for
``contact_loss_time`` in force control goes back to a guarded approach from where the end
effector is (force control alone would accelerate it into the void at ``F_d / K_damp``).

Frames and signs as everywhere (``laws.base``): world frame, wrenches applied by the end
effector to the environment (``F_tip``); pressing down on a table is ``F_d[2] < 0`` and
``d = [0, 0, -1]``.
"""

import math

import numpy as np
import pinocchio as pin

from ..spatial import transform_wrench
from .base import ControlLaw, SensorWrench, TaskReference
from .force import ForceControl, HybridMotionForce
from .impedance import _CartesianBase
from .checks import as_vector, check_wrench

#: Phases of ``ContactTransitions.phase``.
FREE, APPROACH, CONTACT, RELEASE, MISSED = 'free', 'approach', 'contact', 'release', 'missed'
PHASES = (FREE, APPROACH, CONTACT, RELEASE, MISSED)

#: Defaults (see ``ContactTransitions``): m/s, N, s, s, m, s.
APPROACH_SPEED = 0.005
CONTACT_THRESHOLD = 2.0
FORCE_RAMP_IN = 0.5
FORCE_RAMP_OUT = 0.5
MAX_APPROACH_DISTANCE = 0.05
CONTACT_LOSS_TIME = 0.05


def smoothstep(x):
    """Quintic ramp ``10 x^3 - 15 x^4 + 6 x^5`` on [0, 1] (clipped), zero slope at the ends."""
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10.0 + x * (6.0 * x - 15.0))


def _positive(value, what, allow_zero=False):
    value = float(value)
    if not (math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)):
        raise ValueError(f'{what} must be a {"non-negative" if allow_zero else "positive"} '
                         f'finite number, got {value}')
    return value


class ContactTransitions(ControlLaw):
    """Guarded touchdown, force ramps and a clean hand-back around a contact law.

    See the module docstring for the phases. The wrapper keeps no integrators of its own; it
    calls ``inner.reset`` when it is reset.

    Parameters
    ----------
    inner : HybridMotionForce, ForceControl, CartesianImpedance or CartesianSpringDamper
        The law that runs every cycle (task 'pose' or 'position').
    normal : array_like, shape (3,), optional
        Normal of the contact surface, world frame, pointing out of it (any non-zero length):
        force is then pushed along ``-n`` (the sign of ``F_d . n``) whatever the force axes
        of the reference, and the hybrid law gets the natural constraint ``n . v = 0`` in
        contact. Default: the hybrid law's fixed ``constraint`` if it has one (it is then
        switched off out of contact), else the reference's force axes.
    approach_speed : float
        Speed of the guarded approach along the force direction, m/s, > 0 (default 0.005,
        range about 0.001-0.05). The touchdown force peak grows with it: the contact stops
        the end effector's momentum ``m_n v`` (``m_n`` about 4.5 kg on the panda) in about
        the contact's time constant. On the sim's contact (docs/sim.md) the impact stays
        below the 8-10 N set forces of the shipped scenarios at 5 mm/s and below 12 N at
        10 mm/s; a stiff contact at full impedance would push back ``2 m_n v / tau_c``.
    contact_threshold : float
        Measured force along the force direction that counts as contact, N, > 0 (default 2.0;
        keep it above the sensor noise and below the set force).
    force_ramp_in : float
        Time to ramp the force set-point from the touchdown force to the reference's, s,
        >= 0 (default 0.5; 0 = a step).
    force_ramp_out : float
        Time to ramp the force out before the axis returns to motion control, s, >= 0
        (default 0.5).
    max_approach_distance : float
        Travel of the approach without contact after which it stops and holds, m, > 0
        (default 0.05).
    contact_loss_time : float
        In force control, a measured force below half the threshold for this long is a lost
        contact: back to a guarded approach, s, > 0 (default 0.05).

    Attributes
    ----------
    inner : ControlLaw
    phase : str
        One of ``PHASES``: 'free', 'approach', 'contact', 'release' or 'missed'.
    direction : ndarray, shape (3,) or None
        Unit push direction ``d`` of the current or last contact, world frame.
    force_set : ndarray, shape (6,)
        Wrench set-point given to the inner law in this cycle (N, N m); for an impedance law,
        the force its set-point offset stands for.
    reference : TaskReference or None
        The reference given to the inner law in this cycle.
    transitions : list of (float, str)
        ``(t, phase)`` of every phase change since ``reset``.
    """

    def __init__(self, inner, *, normal=None, approach_speed=APPROACH_SPEED,
                 contact_threshold=CONTACT_THRESHOLD, force_ramp_in=FORCE_RAMP_IN,
                 force_ramp_out=FORCE_RAMP_OUT, max_approach_distance=MAX_APPROACH_DISTANCE,
                 contact_loss_time=CONTACT_LOSS_TIME):
        if isinstance(inner, HybridMotionForce):
            self.kind = 'hybrid'
        elif isinstance(inner, ForceControl):
            self.kind = 'drift'
        elif isinstance(inner, _CartesianBase):
            self.kind = 'impedance'
        else:
            raise TypeError('ContactTransitions wraps HybridMotionForce, ForceControl, '
                            f'CartesianImpedance or CartesianSpringDamper, got '
                            f'{type(inner).__name__}')
        self.inner = inner
        self.output = inner.output
        self.approach_speed = _positive(approach_speed, 'approach_speed')
        self.contact_threshold = _positive(contact_threshold, 'contact_threshold')
        self.force_ramp_in = _positive(force_ramp_in, 'force_ramp_in', allow_zero=True)
        self.force_ramp_out = _positive(force_ramp_out, 'force_ramp_out', allow_zero=True)
        self.max_approach_distance = _positive(max_approach_distance, 'max_approach_distance')
        self.contact_loss_time = _positive(contact_loss_time, 'contact_loss_time')
        self.m = inner.m
        self._model = inner.dyn.model
        self._data = self._model.createData()
        self._ee = inner.dyn.ee
        self._flange = inner.dyn.flange
        if normal is None and self.kind == 'hybrid' and inner.constraint is not None:
            A = inner.constraint
            if A.shape[0] != 1 or np.any(A[0, 3:]):
                raise ValueError('ContactTransitions needs a hybrid constraint of one surface '
                                 'normal [n^T 0] (or normal=...)')
            normal = A[0, :3]
        self.normal = None
        if normal is not None:
            n = as_vector(normal, 3, 'normal')
            size = np.linalg.norm(n)
            if not size > 1e-9:
                raise ValueError(f'normal must be a non-zero 3-vector, got {normal}')
            self.normal = n / size
        # The hybrid law is motion-controlled out of contact: its constraint goes in contact.
        self._constraint = self.normal if self.kind == 'hybrid' else None
        self._projectors = {}
        if self._constraint is not None:
            inner.set_constraint(None)
        self._clear()

    uses_wrench = True
    reference_kind = 'task'

    def __getattr__(self, name):
        # The inner law's gains and state (stiffness, kp, ...), for the node's logs and tests.
        if name == 'inner':
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def dyn(self):
        """The inner law's kinematics of the cycle (``TaskDynamics``)."""
        return self.inner.dyn

    @property
    def posture(self):
        """The inner law's null-space posture (``TaskLaw.posture``)."""
        return self.inner.posture

    @posture.setter
    def posture(self, ref):
        self.inner.posture = ref

    def _clear(self):
        self.phase = FREE
        self.direction = None
        self.force_set = np.zeros(6)
        self.reference = None
        self.transitions = []
        self._hold = None          # hand-back clamp: p . d <= s_hold
        self._t0 = 0.0             # start of the current phase, s
        self._p0 = None            # EE position at the start of the approach
        self._s_c = 0.0            # contact position along d
        self._F_from = np.zeros(6)  # wrench the current ramp starts from
        self._axes = None          # motion_axes of the contact
        self._low_since = None

    # ------------------------------------------------------------------ interface
    @property
    def error(self):
        """The inner law's task error ``x_d - x`` (of the reference it was given)."""
        return self.inner.error

    @property
    def rejected(self):
        """Number of ``update`` calls the inner law refused."""
        return self.inner.rejected

    def reset(self, state):
        """Reset the inner law at ``state`` and start in the 'free' phase (no clamp)."""
        self.inner.reset(state)
        if self._constraint is not None:
            self.inner.set_constraint(None)
        self._clear()

    def update(self, t, state, reference, wrench=None):
        """One cycle: the phase logic, then the inner law with the modified reference.

        Parameters
        ----------
        t : float
            Time, s.
        state : RobotState
        reference : TaskReference
            The scenario's reference (``wrench``, ``motion_axes`` say where force is wanted).
        wrench : ndarray, shape (6,)
            Measured wrench applied to the environment, world-aligned at the EE point (N, N m).

        Returns
        -------
        ndarray, shape (n,)
            The inner law's command.
        """
        try:
            if not isinstance(reference, TaskReference):
                raise ValueError('ContactTransitions needs a TaskReference')
            w = check_wrench(wrench, required=True)
            F_ref = as_vector(reference.wrench, 6, 'reference.wrench')
            q = as_vector(getattr(state, 'q', None), self.inner.n, 'state.q')
        except ValueError:
            self.inner.rejected += 1
            raise
        t = float(t)
        pin.forwardKinematics(self._model, self._data, q)
        p = pin.updateFramePlacement(self._model, self._data, self._ee).translation.copy()
        if isinstance(w, SensorWrench):         # the raw reading: to world axes at the EE
            s = pin.updateFramePlacement(self._model, self._data, self._flange)
            w = transform_wrench(w.wrench, s.rotation, s.translation, p)
        S = self._force_projector(reference)
        d = self._push_direction(S, F_ref) if S is not None else None
        # Force axes in motion_axes, or (with a known normal) a set force along it.
        wanted = S is not None and (not np.all(reference.motion_axes[:3]) or d is not None)
        f_meas = float(w[:3].dot(self.direction)) if self.direction is not None else 0.0

        phase = self.phase
        if phase == FREE and d is not None:
            self._start_approach(t, p, d)
        elif phase in (APPROACH, MISSED):
            if not wanted:
                self._hand_back(t, p)
            elif f_meas >= self.contact_threshold:
                self._touch(t, p, f_meas, reference)
            elif phase == APPROACH and (p - self._p0).dot(self.direction) \
                    >= self.max_approach_distance:
                self._enter(MISSED, t)
        elif phase == CONTACT:
            if not wanted:
                self._F_from = self.force_set.copy()
                self._enter(RELEASE, t)
            elif f_meas < 0.5 * self.contact_threshold \
                    and float(self.force_set[:3].dot(self.direction)) >= self.contact_threshold:
                # Force wanted but none measured: the contact is lost.
                if self._low_since is None:
                    self._low_since = t
                elif t - self._low_since >= self.contact_loss_time:
                    self._start_approach(t, p, self.direction)
            else:
                self._low_since = None
        elif phase == RELEASE:
            if wanted:
                self._F_from = self.force_set.copy()
                self._enter(CONTACT, t)
            elif t - self._t0 >= self.force_ramp_out:
                self._hand_back(t, p)
        ref, w_in = self._inner_reference(t, p, reference, w)
        self.reference = ref
        if self._constraint is not None:
            constrained = self.phase in (CONTACT, RELEASE)
            if constrained != (self.inner.constraint is not None):
                self.inner.set_constraint(self._constraint if constrained else None)
        return self.inner.update(t, state, ref, w_in)

    # ------------------------------------------------------------------ phase logic
    def _force_projector(self, ref):
        """Projector (3, 3) onto the reference's force directions, or None (all motion)."""
        axes = np.asarray(ref.motion_axes, dtype=bool).reshape(-1)
        if axes.shape != (6,):
            raise ValueError('reference.motion_axes must have 6 entries')
        key = axes[:3].tobytes()
        if key not in self._projectors:
            if self.normal is not None and self.kind == 'hybrid':
                # the natural constraint decides, whatever motion_axes say
                S = np.outer(self.normal, self.normal)
            elif axes[:3].all():
                S = None
            elif self.normal is not None:
                S = np.outer(self.normal, self.normal)
            elif self.kind == 'drift':
                S = np.eye(3)
            else:
                S = np.diag((~axes[:3]).astype(float))
            self._projectors[key] = S
        return self._projectors[key]

    @staticmethod
    def _push_direction(S, F_ref):
        f = S.dot(F_ref[:3])
        size = np.linalg.norm(f)
        return f / size if size > 1e-9 else None

    def _enter(self, phase, t):
        self.phase = phase
        self._t0 = t
        self.transitions.append((t, phase))

    def _start_approach(self, t, p, d):
        self.direction = d
        self._p0 = p.copy()
        self._hold = None
        self._low_since = None
        self._enter(APPROACH, t)

    def _touch(self, t, p, f_meas, ref):
        self._s_c = float(p.dot(self.direction))
        # The ramp starts at the threshold, not at the impact's transient force.
        self._F_from = np.zeros(6)
        self._F_from[:3] = min(f_meas, self.contact_threshold) * self.direction
        self._low_since = None
        self._enter(CONTACT, t)

    def _hand_back(self, t, p):
        self._hold = float(p.dot(self.direction)) if self.direction is not None else None
        if self.kind == 'impedance' and self.phase == RELEASE:
            # The impedance law's zero-force set-point is the contact position.
            self._hold = min(self._hold, self._s_c)
        self._enter(FREE, t)

    # ------------------------------------------------------------------ references
    def _inner_reference(self, t, p, ref, w):
        """The reference (and wrench) the inner law sees in the current phase."""
        phase, d = self.phase, self.direction
        tau = t - self._t0
        F_ref = np.asarray(ref.wrench, dtype=float)
        zero = np.zeros(6)
        if phase == FREE:
            if self.kind == 'drift':
                self.force_set = F_ref.copy()
                return ref, w
            self.force_set = zero
            return self._free(ref), w
        if phase in (APPROACH, MISSED):
            self.force_set = zero
            travel = 0.0 if phase == MISSED else self.approach_speed
            if self.kind == 'drift':
                # The damped drift K_damp_d v_a d, and no force feedback while approaching:
                # the inner law reads its own set-point as the measured wrench.
                F = np.zeros(6)
                k = np.asarray(self.inner.k_damp, dtype=float)[:3]
                F[:3] = float((d * d * k).sum()) * travel * d
                self.force_set = F
                return self._replace(ref, wrench=F), F.copy()
            if phase == APPROACH:
                s = float(self._p0.dot(d)) + self.approach_speed * tau
            else:
                s = float(self._p0.dot(d)) + self.max_approach_distance
            return self._along(ref, d, s, travel, all_motion=True), w
        # CONTACT and RELEASE: the force set-point ramps.
        if phase == CONTACT:
            r = smoothstep(tau / self.force_ramp_in) if self.force_ramp_in > 0.0 else 1.0
            axes = np.asarray(ref.motion_axes, dtype=bool)
            self._axes = axes
            if r >= 1.0 and self.kind != 'impedance':
                self.force_set = F_ref.copy()
                return ref, w                   # ramped in: the reference as it is
            F = self._F_from + r * (F_ref - self._F_from)
        else:
            r = smoothstep(tau / self.force_ramp_out) if self.force_ramp_out > 0.0 else 1.0
            F = (1.0 - r) * self._F_from
            axes = self._axes
        self.force_set = F
        if self.kind == 'impedance':
            K = np.asarray(self.inner.stiffness, dtype=float)[:3]
            k_d = float((d * d * K).sum())
            depth = float(F[:3].dot(d)) / k_d if k_d > 0.0 else 0.0
            return self._along(ref, d, self._s_c + depth, 0.0, all_motion=True), w
        return self._replace(ref, wrench=F, motion_axes=axes), w

    @staticmethod
    def _replace(ref, **changes):
        fields = dict(position=ref.position, rotation=ref.rotation, twist=ref.twist,
                      accel=ref.accel, wrench=ref.wrench, motion_axes=ref.motion_axes)
        fields.update(changes)
        return TaskReference(**fields)

    def _along(self, ref, d, s, speed, all_motion):
        """``ref`` with its component along ``d`` replaced: position ``s``, speed ``speed``."""
        p = np.asarray(ref.position, dtype=float)
        twist = np.array(ref.twist, dtype=float)
        accel = np.array(ref.accel, dtype=float)
        p = p + (s - p.dot(d)) * d
        twist[:3] += (speed - twist[:3].dot(d)) * d
        accel[:3] -= accel[:3].dot(d) * d
        axes = np.ones(6, dtype=bool) if all_motion else ref.motion_axes
        return self._replace(ref, position=p, twist=twist, accel=accel, wrench=np.zeros(6),
                             motion_axes=axes)

    def _free(self, ref):
        """Motion control on every axis, never deeper along ``d`` than the hand-back position."""
        d = self.direction
        if self._hold is None or float(np.asarray(ref.position, dtype=float).dot(d)) \
                <= self._hold:
            if np.asarray(ref.motion_axes, dtype=bool).all():
                return ref
            return self._replace(ref, wrench=np.zeros(6), motion_axes=np.ones(6, dtype=bool))
        return self._along(ref, d, self._hold, 0.0, True)


__all__ = ['APPROACH', 'CONTACT', 'ContactTransitions', 'FREE', 'MISSED', 'PHASES', 'RELEASE',
           'smoothstep']
