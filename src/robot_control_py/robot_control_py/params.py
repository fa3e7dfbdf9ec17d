"""Node parameters as declarative specs: one style for the sim, the controllers and the generator.

Each node lists its parameters as ``ParamSpec`` values (name, type, default, range or
choices, array lengths, read-only, description; built with ``Float``, ``FloatArray``,
``Int``, ``Bool``, ``String``). A ``ParameterTable`` declares them on the node with an rclpy
``ParameterDescriptor`` each (description, ``FloatingPointRange`` / ``IntegerRange``,
``additional_constraints`` text for choices and lengths, ``read_only``), so that
``ros2 param describe`` tells users what a value may be, and installs one
``add_on_set_parameters_callback`` that refuses, with the reason, any value that breaks a spec
(rclpy itself checks types, read-only flags and scalar ranges; the table adds arrays,
choices and finiteness), followed by the node's own cross-parameter check. The README's
parameter reference is rendered from the specs (``markdown_table``) without starting nodes.

The node's ``~/set_parameters`` service (what ``ros2 param set`` and ``ros2 param load``
call) is answered by ``ParameterTable.set_batch``, so that loading a ``ros2 param dump`` is
idempotent and harmless:

* a value equal to the current one is a no-op (no callback, no rebuild), read-only
  parameters included (rclpy itself refuses any set of a read-only parameter);
* a changed read-only parameter is refused with what to do instead;
* an empty YAML list (``[]``, which rclpy reads as a bool array) is a double array for a
  double-array spec;
* a ``command`` parameter (``active``, the sim's ``active_controller``, the generator's
  ``scenario``: they act, they do not configure) is taken only when set on its own; in a
  call that sets other parameters too (a loaded file) a change is refused with the reason;
* the changed parameters of one call are validated and committed together (one
  ``set_parameters_atomically``: one law rebuild per call); only if that fails is each one
  tried alone, so that every parameter still gets its own result, as rclpy gives it.

Typical use::

    SPECS = (FloatArray('kp', [100.0], 0.0, 1e6, 'Proportional gain, N m/rad', lengths=(1, 7)),)
    table = ParameterTable(self)
    values = table.declare(SPECS)
    table.install(validate=self._validate, commit=self._commit)

``validate(changes, proposed)`` returns None or a reason string; ``commit(changes)`` runs
after rclpy stored the values (``add_post_set_parameters_callback``).
"""

from dataclasses import dataclass, replace
import array
import math
from typing import Optional, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterNotDeclaredException, ParameterUninitializedException
from rclpy.parameter import Parameter

#: rclpy parameter type names, as the parameter reference writes them.
TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'int',
    ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double[]',
    ParameterType.PARAMETER_STRING_ARRAY: 'string[]',
}


@dataclass
class ParamSpec:
    """What a parameter may be: type, default, range or choices, and what it means.

    Attributes
    ----------
    name : str
    type : int
        ``rcl_interfaces.msg.ParameterType`` constant.
    default : object
        Declared default (before any override). None for a double array means empty
        (``[]``: rclpy cannot declare an empty array default, so the table declares it
        typed and then sets it to an empty double array).
    description : str
        One or two sentences with the unit.
    lo, hi : float, optional
        Inclusive range of a number or of every entry of a double array.
    choices : tuple of str, optional
        Allowed values of a string parameter.
    lengths : tuple of int, optional
        Allowed lengths of a double array (e.g. ``(1, n)``: one value for all joints, or one
        per joint).
    read_only : bool
        Fixed at start-up (``--ros-args -p name:=value`` or a params file): the descriptor
        is read-only; setting the current value again is accepted (a no-op).
    group : str
        Free tag for the node (e.g. ``'law'``: a change rebuilds the control law).
    command : bool
        The parameter acts rather than configures (``active``, ``scenario``): a change is
        taken only when it is set on its own, never from a call that sets other parameters
        too (``ros2 param load`` of a dump); see ``ParameterTable.set_batch``.
    """

    name: str
    type: int
    default: object
    description: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    choices: Optional[Tuple[str, ...]] = None
    lengths: Optional[Tuple[int, ...]] = None
    read_only: bool = False
    group: str = ''
    command: bool = False

    @property
    def type_name(self):
        """The rclpy type name ('double', 'double_array', ...)."""
        return TYPE_NAMES.get(self.type, str(self.type))

    def constraints(self):
        """Human-readable constraints: range, choices, lengths."""
        parts = []
        if self.choices is not None:
            parts.append('one of: ' + ' | '.join(self.choices))
        if self.lo is not None or self.hi is not None:
            parts.append(f'range [{_fmt(self.lo)}, {_fmt(self.hi)}]')
        if self.lengths is not None:
            parts.append('length ' + ' or '.join(str(n) for n in self.lengths)
                         + (' (1 = same value for every entry)' if 1 in self.lengths else ''))
        if self.read_only:
            parts.append(f'read-only: set it at start-up, --ros-args -p {self.name}:=<value>')
        if self.command:
            parts.append('a command: taken when set on its own, not from a loaded file')
        return '; '.join(parts)

    def descriptor(self):
        """The rclpy ``ParameterDescriptor`` (type, description, range, constraints)."""
        d = ParameterDescriptor(type=self.type, description=self.description,
                                additional_constraints=self.constraints(),
                                read_only=self.read_only)
        if self.type == ParameterType.PARAMETER_DOUBLE and self.lo is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.lo), to_value=float(self.hi), step=0.0)]
        elif self.type == ParameterType.PARAMETER_INTEGER and self.lo is not None:
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi),
                                            step=1)]
        return d

    def check(self, value):
        """Return None if ``value`` satisfies the spec, else the reason (a sentence)."""
        if self.type == ParameterType.PARAMETER_DOUBLE:
            return self._check_number(float(value), self.name)
        if self.type == ParameterType.PARAMETER_INTEGER:
            return self._check_number(int(value), self.name)
        if self.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
            values = [] if value is None else list(value)
            if self.lengths is not None and len(values) not in self.lengths:
                return (f'{self.name} needs {" or ".join(str(n) for n in self.lengths)} '
                        f'entries, got {len(values)}')
            for i, v in enumerate(values):
                reason = self._check_number(float(v), f'{self.name}[{i}]')
                if reason:
                    return reason
            return None
        if self.type == ParameterType.PARAMETER_STRING and self.choices is not None:
            if value not in self.choices:
                return (f"{self.name} must be one of {', '.join(self.choices)}; "
                        f"got '{value}'")
        return None

    def _check_number(self, v, label):
        if isinstance(v, float) and not math.isfinite(v):
            return f'{label} must be finite, got {v}'
        if self.lo is not None and v < self.lo:
            return f'{label} = {v} is below its range [{_fmt(self.lo)}, {_fmt(self.hi)}]'
        if self.hi is not None and v > self.hi:
            return f'{label} = {v} is above its range [{_fmt(self.lo)}, {_fmt(self.hi)}]'
        return None


def _fmt(x):
    return '-' if x is None else f'{x:g}'


def Float(name, default, lo, hi, description, **kwargs):
    """Spec of a double in ``[lo, hi]``."""
    return ParamSpec(name, ParameterType.PARAMETER_DOUBLE, float(default), description,
                     lo=lo, hi=hi, **kwargs)


def FloatArray(name, default, lo, hi, description, lengths=None, **kwargs):
    """Spec of a double array whose entries lie in ``[lo, hi]`` (``default`` None: empty)."""
    return ParamSpec(name, ParameterType.PARAMETER_DOUBLE_ARRAY,
                     None if default is None else [float(v) for v in default], description,
                     lo=lo, hi=hi, lengths=None if lengths is None else tuple(lengths),
                     **kwargs)


def Int(name, default, lo, hi, description, **kwargs):
    """Spec of an integer in ``[lo, hi]``."""
    return ParamSpec(name, ParameterType.PARAMETER_INTEGER, int(default), description,
                     lo=lo, hi=hi, **kwargs)


def Bool(name, default, description, **kwargs):
    """Spec of a bool."""
    return ParamSpec(name, ParameterType.PARAMETER_BOOL, bool(default), description, **kwargs)


def String(name, default, description, choices=None, **kwargs):
    """Spec of a string, optionally one of ``choices``."""
    return ParamSpec(name, ParameterType.PARAMETER_STRING, str(default), description,
                     choices=None if choices is None else tuple(choices), **kwargs)


def with_default(spec, default):
    """``spec`` with another default (a node that shares a spec but not its default)."""
    return replace(spec, default=default)


class ParameterTable:
    """Declares a node's parameters from ``ParamSpec`` and validates every change.

    Parameters
    ----------
    node : rclpy.node.Node

    Attributes
    ----------
    specs : dict
        Parameter name -> ``ParamSpec``, in declaration order.
    """

    def __init__(self, node):
        self.node = node
        self.specs = {}
        self._validate = None
        self._commit = None
        self._notes = None
        self._note = ''             # the note of the last accepted change (set_batch)
        self._pending_note = ''     # the note of the change being validated
        self._installed = False

    def declare(self, specs):
        """Declare every spec on the node; return their effective values (name -> value).

        Raises
        ------
        ValueError
            If a value given at start-up (``-p name:=value`` or a params file) breaks its
            spec; the message says which parameter and why.
        """
        for spec in specs:
            if spec.name in self.specs:
                raise ValueError(f'parameter {spec.name} declared twice')
            default = spec.default
            if default is None and spec.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
                default = Parameter.Type.DOUBLE_ARRAY       # typed, not set
            descriptor = spec.descriptor()
            if default is not Parameter.Type.DOUBLE_ARRAY:
                self.node.declare_parameter(spec.name, default, descriptor)
            else:
                # An uninitialised parameter makes rclpy's get_parameters service fail for
                # every name asked with it (ros2 param dump prints nothing): unless given at
                # start-up it becomes an empty double array, then gets its read-only flag.
                descriptor.read_only = False
                self.node.declare_parameter(spec.name, default, descriptor)
                if self.node.get_parameter_or(spec.name).type_ == Parameter.Type.NOT_SET:
                    self.node.set_parameters([Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                                        [])])
                if spec.read_only:
                    self.node.set_descriptor(spec.name, spec.descriptor())
            self.specs[spec.name] = spec
            reason = spec.check(self.value(spec.name))
            if reason:
                raise ValueError(f'invalid start-up value for parameter {spec.name}: {reason}')
        return {spec.name: self.value(spec.name) for spec in specs}

    def value(self, name):
        """Current value of a declared parameter (arrays as lists, an unset array as [])."""
        try:
            v = self.node.get_parameter(name).value
        except ParameterUninitializedException:
            return []
        return list(v) if isinstance(v, (list, tuple, array.array)) else v

    def values(self):
        """Current values of the declared parameters, name -> value (arrays as lists)."""
        return {name: self.value(name) for name in self.specs}

    # -- validation -----------------------------------------------------------------------

    def install(self, validate=None, commit=None, notes=None):
        """Add the validation callback (and the commit callback) to the node.

        Call it once, after every parameter is declared. It also makes the node's
        ``~/set_parameters`` and ``~/set_parameters_atomically`` services answer through
        ``set_batch`` (see the module docstring).

        Parameters
        ----------
        validate : callable, optional
            ``validate(changes, proposed) -> None or str``; ``changes`` maps the names being
            set to their new values, ``proposed`` is every declared value after the change.
            A string refuses the whole change with that reason.
        commit : callable, optional
            ``commit(changes)``, run after rclpy stored accepted values.
        notes : callable, optional
            ``notes(changes, proposed) -> str``: what an accepted change does not do (a gain
            the active gain mode ignores, say). A non-empty text is logged as a warning once
            the change is stored and is the ``reason`` of the successful result that
            ``ros2 param set`` and ``ros2 param load`` print.
        """
        if self._installed:
            raise RuntimeError('ParameterTable.install called twice')
        self._validate, self._commit, self._notes = validate, commit, notes
        self._note = ''
        self.node.add_on_set_parameters_callback(self._on_set)
        self.node.add_post_set_parameters_callback(self._on_post_set)
        self._serve_parameter_services()
        self._installed = True

    def _serve_parameter_services(self):
        """Answer the node's set_parameters services with ``set_batch``."""
        base = self.node.get_fully_qualified_name().rstrip('/')
        for srv in self.node.services:
            if srv.srv_type is SetParameters and srv.service_name == base + '/set_parameters':
                srv.callback = self._serve_set_parameters
            elif (srv.srv_type is SetParametersAtomically
                  and srv.service_name == base + '/set_parameters_atomically'):
                srv.callback = self._serve_set_parameters_atomically

    def _serve_set_parameters(self, request, response):
        params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        response.results = self.set_batch(params)
        return response

    def _serve_set_parameters_atomically(self, request, response):
        params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        results = self.set_batch(params, atomic=True)
        response.result = results[0] if results else SetParametersResult(successful=True)
        return response

    # -- one set_parameters call ------------------------------------------------------------

    def _coerce(self, p):
        """``p`` with an empty array as a double array where the spec is one."""
        spec = self.specs.get(p.name)
        if (spec is not None and spec.type == ParameterType.PARAMETER_DOUBLE_ARRAY
                and p.type_ != Parameter.Type.DOUBLE_ARRAY
                and isinstance(p.value, (list, tuple, array.array)) and len(p.value) == 0):
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [])
        return p

    def _unchanged(self, p):
        """True when ``p`` has the type and value the declared parameter has now."""
        node = self.node
        if not node.has_parameter(p.name):
            return False
        current = node.get_parameter_or(p.name)
        if current.type_ != p.type_:
            return False
        a, b = current.value, p.value
        if isinstance(a, (list, tuple, array.array)):
            return list(a) == list(b)
        return a == b

    def _refusal(self, p, several):
        """Why a changed ``p`` is refused before rclpy sees it ('' if it is not)."""
        spec = self.specs.get(p.name)
        if spec is None:
            return ''
        name = self.node.get_fully_qualified_name()
        if spec.read_only:
            return (f'{p.name} is read-only: it is fixed when the node starts (ros2 run ... '
                    f'--ros-args -p {p.name}:=<value>, or a params file); it is '
                    f'{_cell(self.value(p.name))}')
        if spec.command and several:
            return (f'{p.name} is a command, not configuration: it is not taken from a call '
                    f'that sets other parameters too (a loaded file or dump); set it on its '
                    f'own: ros2 param set {name} {p.name} <value>')
        return ''

    def set_batch(self, params, atomic=False):
        """Set ``params`` as one ``ros2 param set`` / ``ros2 param load`` call does.

        Parameters
        ----------
        params : list of rclpy.parameter.Parameter
        atomic : bool
            All or nothing (the ``set_parameters_atomically`` service): one result.

        Returns
        -------
        list of SetParametersResult
            One per parameter (one in all when ``atomic``): unchanged values succeed as
            no-ops, changed read-only ones and commands in a call with others are refused
            with the reason, the other changes are validated and committed together (one
            law rebuild) or, if together they fail, each alone.
        """
        params = [self._coerce(p) for p in params]
        several = len(params) > 1
        results = [None] * len(params)
        changed = []
        for i, p in enumerate(params):
            if self._unchanged(p):
                results[i] = SetParametersResult(successful=True)
                continue
            reason = self._refusal(p, several)
            if reason:
                results[i] = SetParametersResult(successful=False, reason=reason)
                if atomic:
                    return [results[i]]
            else:
                changed.append(i)
        if not changed:
            return [SetParametersResult(successful=True)] if atomic else results
        together = self._set_atomically([params[i] for i in changed])
        if together.successful or atomic or len(changed) == 1:
            if atomic:
                return [together]
            for i in changed:
                results[i] = together
            return results
        for i in changed:
            results[i] = self._set_atomically([params[i]])
        return results

    def _set_atomically(self, params):
        self._note = ''
        try:
            result = self.node.set_parameters_atomically(params)
        except ParameterNotDeclaredException as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if result.successful and self._note:
            result.reason = self._note
        self._note = ''
        return result

    # -- the callbacks ----------------------------------------------------------------------

    def _changes(self, params):
        changes = {}
        for p in params:
            value = p.value
            spec = self.specs.get(p.name)
            if spec is not None and spec.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
                value = [float(v) for v in value]
            changes[p.name] = value
        return changes

    def _on_set(self, params):
        self._pending_note = ''
        for p in params:
            spec = self.specs.get(p.name)
            if spec is not None:
                reason = spec.check(p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        changes = self._changes(params)
        if self._validate is not None or self._notes is not None:
            proposed = self.values()
            proposed.update(changes)
            try:
                reason = (self._validate(changes, proposed) if self._validate is not None
                          else None)
                if not reason and self._notes is not None:
                    self._pending_note = self._notes(changes, proposed) or ''
            except Exception as exc:  # a bug in a check must not take the node down
                reason = f'validation failed: {type(exc).__name__}: {exc}'
            if reason:
                return SetParametersResult(successful=False, reason=str(reason))
        return SetParametersResult(successful=True)

    def _on_post_set(self, params):
        note, self._pending_note = self._pending_note, ''
        if self._commit is not None:
            self._commit(self._changes(params))
        if note:
            self._note = note
            self.node.get_logger().warning(note)


def _cell(value):
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        items = list(value)
        if len(items) > 8:
            return f'[{_cell(items[0])}, ... ({len(items)} values)]'
        return '[' + ', '.join(_cell(v) for v in items) + ']'
    if isinstance(value, str):
        return repr(value)
    return str(value)


def markdown_table(specs):
    """The parameter reference of one node: a Markdown table of its specs, sorted by name."""
    rows = ['| parameter | type | default | range / choices | description |',
            '|---|---|---|---|---|']
    for spec in sorted(specs, key=lambda s: s.name):
        ro = ' (read-only)' if spec.read_only else ''
        default = '`[]`' if spec.default is None else f'`{_cell(spec.default)}`'
        text = spec.description.replace('|', '\\|').replace('\n', ' ')
        cons = spec.constraints().replace('|', '\\|')
        rows.append(f'| `{spec.name}` | {spec.type_name}{ro} | {default} | {cons} | {text} |')
    return '\n'.join(rows)
