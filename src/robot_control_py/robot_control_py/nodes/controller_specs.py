"""Parameter specs every controller node shares, and the helpers around them."""

from dataclasses import replace
import math

import numpy as np

from robot_control_py import conversions
from robot_control_py.design import max_stable_natural_frequency, sampled_stability_problem
from robot_control_py.model import robot_names
from robot_control_py.params import Bool, Float, Int, String
from robot_control_py.tap import RECORD_FILE


#: What the descriptions say about a gain the active gain mode or law does not use.
UNUSED_NOTE = ('Where the gain_mode or the law does not use it, a new value is stored but '
               'has no effect (the set result and a warning say so, with the gains in use).')

#: Parameters whose range is bounded by the state rate (critically damped unit-mass loops).
RATE_BOUNDED = ('natural_frequency', 'posture_frequency')


def rate_bounded(specs, state_rate):
    """``specs`` with the range of the RATE_BOUNDED ones cut at the largest stable ``w``."""
    w_max = max_stable_natural_frequency(1.0 / state_rate)
    return tuple(replace(s, hi=min(s.hi, float(math.floor(w_max - 1e-9))))
                 if s.name in RATE_BOUNDED else s for s in specs)


def describe_law(law_name, law):
    """One line naming the law and its main gains (for logs)."""
    text = f'{law_name} ({type(law).__name__})'
    law = getattr(law, 'inner', law)            # ContactTransitions: the law inside
    pid = getattr(law, 'pid', None)
    source = pid if pid is not None else law
    for attr in ('kp', 'ki', 'kd', 'stiffness', 'k_fp', 'k_fi'):
        v = getattr(source, attr, None)
        if isinstance(v, np.ndarray):
            text += f' {attr}={np.round(v, 4).tolist()}'
    return text


def common_specs(laws, law_mode, law_description):
    """Specs of the parameters every controller has (they do not depend on the robot).

    Parameters
    ----------
    laws : sequence of str
        The node's laws; the first is the default.
    law_mode : callable
        ``law_mode(law_name) -> names.EFFORT or names.VELOCITY``.
    law_description : str
        Text of the ``law`` parameter description.

    Returns
    -------
    tuple of robot_control_py.params.ParamSpec
    """
    laws = tuple(laws)
    modes = tuple(sorted({law_mode(law) for law in laws}))
    return (
        Bool('active', False,
             'True hands control to this controller (the sim applies its commands); the '
             'previously active controller stops. Set false by the node when another '
             'controller takes over or the sim refuses.', command=True),
        String('robot', 'panda',
               'Robot model the controller is built for (must match the sim).',
               choices=robot_names(), read_only=True),
        String('law', laws[0], law_description, choices=laws, group='law'),
        String('command_mode', law_mode(laws[0]),
               'What the commands are: joint torques (effort, N m) or joint velocities '
               '(velocity, rad/s). It follows the law: setting law changes it too.',
               choices=modes, group='law'),
        Float('model_mass_scale', 1.0, 0.1, 10.0,
              "Scale of every link mass and inertia in the controller's model (1 = "
              'exact); shows how the model-based laws cope with model error. The sim is '
              'unchanged.', group='model'),
    ) + _loop_specs()


def _loop_specs():
    """The cycle, reference-check and diagnostics parameters of every controller."""
    return (
        Float('control_rate', 0.0, 0.0, 100000.0,
              'Rate of the control law in Hz of sim time; 0 = event mode: one law update '
              'per received joint state. Between updates the last command is re-sent '
              '(zero-order hold), so every state is answered.'),
        Int('state_publish_divider', 1, 1, 100000,
            'Publish ~/controller_state every N control cycles while active (1 = each '
            'cycle).'),
        Float('reference_timeout', 0.0, 0.0, 3600.0,
              'A reference older than this (s of sim time) is stale and the node holds the '
              'measured position instead; 0 = references never go stale.'),
        Float('reference_sync_period', 0.0, 0.0, 1.0,
              'Lockstep with a state-synchronous trajectory_generator (sync_to_states): '
              'answer a state only once a reference stamped later than (state stamp - '
              "this period) has arrived, so set-points are never late; the generator's "
              '1/rate, s. Only for the states its stream covers (/trajectory_generator/'
              'stream: not once it has yielded). A reference stamped up to 0.25 s after '
              'the latest state (the generator publishes ahead) is used from the state of '
              'its stamp on, and one stamped before the last one taken changes nothing. '
              '0 = off. The launcher sets it in lockstep.'),
        Float('activation_timeout', 5.0, 0.1, 60.0,
              'How long to wait for the sim to confirm an activation, s (wall clock); '
              'after that active is set back to false.'),
        Float('state_rate', 1000.0, 1.0, 10000.0,
              "The sim's state rate the gains are checked against, Hz: gains that make "
              'the loop sampled at this rate unstable are refused, and so is an '
              'activation while the sim runs slower.', read_only=True),
        Float('max_reference_acceleration', conversions.MAX_REFERENCE_ACCELERATION, 0.01, 1e4,
              'References are checked against the robot: joint positions within the URDF '
              'range, speeds within its velocity limits, accelerations below this, '
              'rad/s^2 (task references: within reach and max_reference_speed).'),
        Float('max_reference_speed', conversions.MAX_REFERENCE_SPEED, 0.01, 10.0,
              'Largest linear speed of a task reference, m/s (the sim stops the arm above '
              'its max_ee_speed).'),
        Float('diagnostics_rate', 1.0, 0.0, 100.0,
              '/diagnostics messages per second of wall time (rate, cycle time, holds, '
              'rejections, protective stop); 0 = none.'),
        RECORD_FILE,
    )


def follow_law(params, laws, law_mode, current_mode):
    """``params`` plus command_mode when ``law`` is set alone and its mode differs.

    Parameters
    ----------
    params : list of rclpy.parameter.Parameter
        The parameters of one set call.
    laws : sequence of str
    law_mode : callable
    current_mode : str

    Returns
    -------
    list
        The parameters to set (the input, plus a command_mode one where needed).
    """
    from rclpy.parameter import Parameter
    names_set = {p.name for p in params}
    out = list(params)
    if 'law' in names_set and 'command_mode' not in names_set:
        law = next(p.value for p in params if p.name == 'law')
        if isinstance(law, str) and law in laws and law_mode(law) != current_mode:
            out.append(Parameter('command_mode', value=law_mode(law)))
    return out


def mode_problem(law_mode, values):
    """Why ``values``' command_mode does not fit its law, or None."""
    mode = law_mode(values['law'])
    if values['command_mode'] != mode:
        return (f"law '{values['law']}' commands {mode}, but command_mode is "
                f"'{values['command_mode']}'; set law (command_mode follows it)")
    return None


def ignored_note(changes, ignored, in_use):
    """The set result's note for changed parameters the configuration does not use.

    Parameters
    ----------
    changes : iterable of str
        Names of the changed parameters.
    ignored : dict
        Name -> why it is not used (``ControllerNode.ignored_parameters``).
    in_use : str
        The law and its gains in use (``describe_law``).

    Returns
    -------
    str
        '' when every change is used.
    """
    by_reason = {}
    for name in changes:
        if name in ignored:
            by_reason.setdefault(ignored[name], []).append(name)
    if not by_reason:
        return ''
    parts = [f"{', '.join(keys)} {'is' if len(keys) == 1 else 'are'} stored but not used: "
             f'{why}' for why, keys in by_reason.items()]
    return '; '.join(parts) + f'. In use: {in_use}'


def check_sampled(kp, kd, period, ki, inertia, labels, what):
    """Raise ValueError with the reason if the gains make the loop sampled every ``period``
    (s) unstable (``design.sampled_stability_problem``)."""
    reason = sampled_stability_problem(kp, kd, period, ki, inertia, labels, what)
    if reason:
        raise ValueError(reason)
