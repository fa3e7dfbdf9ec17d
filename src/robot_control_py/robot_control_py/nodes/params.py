"""Parameter declaration with descriptors, ranges and validation, shared by the controller nodes.

Every parameter a node declares through a ``ParameterTable`` carries an rclpy
``ParameterDescriptor`` with a description, a ``FloatingPointRange`` / ``IntegerRange`` for
numbers and ``additional_constraints`` text for choices and array lengths, so that
``ros2 param describe`` tells users what a value may be. The table then installs one
``add_on_set_parameters_callback`` that refuses, with the reason, any value that breaks the
declared constraints (rclpy itself checks types, read-only flags and the ranges of scalars;
the table adds arrays, choices and finiteness), followed by the node's own cross-parameter
check. ``describe_parameters`` lists what was declared, for the README's parameter reference.

Typical use inside a node's ``__init__``::

    table = ParameterTable(self)
    kp = table.declare_float_array('kp', [100.0], 0.0, 1e6, 'Proportional gain, N m/rad',
                                   lengths=(1, n))
    table.install(validate=self._validate, commit=self._commit)

``validate(changes, proposed)`` returns None or a reason string; ``commit(changes)`` runs
after rclpy stored the values (``add_post_set_parameters_callback``).
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)

#: rclpy parameter type names used in descriptors and in ``describe_parameters``.
TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string_array',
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
        Declared default (before any override).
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
        rclpy refuses changes after declaration.
    group : str
        Free tag for the node (e.g. ``'law'``: a change rebuilds the control law).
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
    extra: dict = field(default_factory=dict)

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
            parts.append('read-only (set at start-up)')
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
            values = list(value)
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
        self._installed = False
        node._parameter_table = self

    # -- declaration ----------------------------------------------------------------------

    def declare(self, spec):
        """Declare ``spec`` on the node; return the effective value (override or default).

        Raises
        ------
        ValueError
            If the value given at start-up (``-p name:=value`` or a params file) breaks the
            spec; the message says which parameter and why.
        """
        if spec.name in self.specs:
            raise ValueError(f'parameter {spec.name} declared twice')
        param = self.node.declare_parameter(spec.name, spec.default, spec.descriptor())
        value = param.value
        reason = spec.check(value)
        if reason:
            self.node.undeclare_parameter(spec.name)
            raise ValueError(f'invalid start-up value for parameter {spec.name}: {reason}')
        self.specs[spec.name] = spec
        return value

    def declare_float(self, name, default, lo, hi, description, **kwargs):
        """Declare a double with an inclusive range ``[lo, hi]``; return its value."""
        return self.declare(ParamSpec(name, ParameterType.PARAMETER_DOUBLE, float(default),
                                      description, lo=lo, hi=hi, **kwargs))

    def declare_float_array(self, name, default, lo, hi, description, lengths=None, **kwargs):
        """Declare a double array whose entries lie in ``[lo, hi]``; return it as a list."""
        return list(self.declare(ParamSpec(
            name, ParameterType.PARAMETER_DOUBLE_ARRAY, [float(v) for v in default],
            description, lo=lo, hi=hi, lengths=None if lengths is None else tuple(lengths),
            **kwargs)))

    def declare_int(self, name, default, lo, hi, description, **kwargs):
        """Declare an integer with an inclusive range ``[lo, hi]``; return its value."""
        return self.declare(ParamSpec(name, ParameterType.PARAMETER_INTEGER, int(default),
                                      description, lo=lo, hi=hi, **kwargs))

    def declare_bool(self, name, default, description, **kwargs):
        """Declare a bool; return its value."""
        return self.declare(ParamSpec(name, ParameterType.PARAMETER_BOOL, bool(default),
                                      description, **kwargs))

    def declare_string(self, name, default, description, choices=None, **kwargs):
        """Declare a string (optionally one of ``choices``); return its value."""
        return self.declare(ParamSpec(name, ParameterType.PARAMETER_STRING, str(default),
                                      description,
                                      choices=None if choices is None else tuple(choices),
                                      **kwargs))

    # -- validation -----------------------------------------------------------------------

    def install(self, validate=None, commit=None):
        """Add the validation callback (and the commit callback) to the node.

        Call it once, after every parameter is declared (rclpy runs these callbacks for
        declarations too).

        Parameters
        ----------
        validate : callable, optional
            ``validate(changes, proposed) -> None or str``; ``changes`` maps the names being
            set to their new values, ``proposed`` is every declared value after the change.
            A string refuses the whole change with that reason.
        commit : callable, optional
            ``commit(changes)``, run after rclpy stored accepted values.
        """
        if self._installed:
            raise RuntimeError('ParameterTable.install called twice')
        self._validate, self._commit = validate, commit
        self.node.add_on_set_parameters_callback(self._on_set)
        if commit is not None:
            self.node.add_post_set_parameters_callback(self._on_post_set)
        self._installed = True

    def values(self):
        """Current values of the declared parameters, name -> value (arrays as lists)."""
        out = {}
        for name in self.specs:
            v = self.node.get_parameter(name).value
            out[name] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v
        return out

    def _on_set(self, params):
        changes = {}
        for p in params:
            spec = self.specs.get(p.name)
            value = p.value
            if spec is not None:
                reason = spec.check(value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                if spec.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
                    value = [float(v) for v in value]
            changes[p.name] = value
        if self._validate is not None:
            proposed = self.values()
            proposed.update(changes)
            try:
                reason = self._validate(changes, proposed)
            except Exception as exc:  # a bug in a check must not take the node down
                reason = f'validation failed: {type(exc).__name__}: {exc}'
            if reason:
                return SetParametersResult(successful=False, reason=str(reason))
        return SetParametersResult(successful=True)

    def _on_post_set(self, params):
        changes = {}
        for p in params:
            v = p.value
            if self.specs.get(p.name) is not None and \
                    self.specs[p.name].type == ParameterType.PARAMETER_DOUBLE_ARRAY:
                v = [float(x) for x in v]
            changes[p.name] = v
        self._commit(changes)

    # -- documentation --------------------------------------------------------------------

    def rows(self):
        """One dict per declared parameter: name, type, default, value, constraints, text."""
        out = []
        for name, spec in self.specs.items():
            value = self.node.get_parameter(name).value
            out.append({'name': name, 'type': spec.type_name, 'default': spec.default,
                        'value': list(value) if spec.type_name.endswith('array') else value,
                        'constraints': spec.constraints(), 'description': spec.description,
                        'read_only': spec.read_only, 'group': spec.group})
        return out


def table_of(node):
    """Return the ``ParameterTable`` of ``node`` (created on first use)."""
    table = getattr(node, '_parameter_table', None)
    return table if table is not None else ParameterTable(node)


# Module-level helpers: declare on the node's table.

def declare_float(node, name, default, lo, hi, description, **kwargs):
    """Declare a double parameter with a range on ``node``; see ``ParameterTable``."""
    return table_of(node).declare_float(name, default, lo, hi, description, **kwargs)


def declare_float_array(node, name, default, lo, hi, description, lengths=None, **kwargs):
    """Declare a double-array parameter with an entry range on ``node``."""
    return table_of(node).declare_float_array(name, default, lo, hi, description,
                                              lengths=lengths, **kwargs)


def declare_int(node, name, default, lo, hi, description, **kwargs):
    """Declare an integer parameter with a range on ``node``."""
    return table_of(node).declare_int(name, default, lo, hi, description, **kwargs)


def declare_bool(node, name, default, description, **kwargs):
    """Declare a bool parameter on ``node``."""
    return table_of(node).declare_bool(name, default, description, **kwargs)


def declare_string(node, name, default, description, choices=None, **kwargs):
    """Declare a string parameter (optionally with choices) on ``node``."""
    return table_of(node).declare_string(name, default, description, choices=choices,
                                         **kwargs)


def describe_parameters(node):
    """List every parameter ``node`` declared through a ``ParameterTable``.

    Returns
    -------
    list of dict
        Keys: name, type, default, value, constraints, description, read_only, group.
    """
    table = getattr(node, '_parameter_table', None)
    return [] if table is None else table.rows()


def markdown_table(rows):
    """Render ``describe_parameters`` rows as a Markdown table (for the README)."""
    lines = ['| parameter | type | default | constraints | description |',
             '|---|---|---|---|---|']
    for r in rows:
        default = r['default']
        if isinstance(default, float):
            default = f'{default:g}'
        elif isinstance(default, list):
            default = '[' + ', '.join(f'{v:g}' for v in default) + ']'
        text = r['description'].replace('|', '\\|')
        cons = r['constraints'].replace('|', '\\|')
        lines.append(f"| `{r['name']}` | {r['type']} | `{default}` | {cons} | {text} |")
    return '\n'.join(lines)


def document_nodes(node_factories, args=None):
    """Markdown parameter reference of several nodes, generated from the code.

    Creates each node in a private rclpy context, reads its table and destroys it.

    Parameters
    ----------
    node_factories : iterable of callable
        Each ``factory(context=ctx)`` returns a node (e.g. the node classes).
    args : list of str, optional
        rclpy arguments (e.g. ``['--ros-args', '-p', 'robot:=ur5']``).

    Returns
    -------
    str
        One ``### <node name>`` section per node.
    """
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(args=args, context=ctx)
    out = []
    try:
        for factory in node_factories:
            node = factory(context=ctx)
            try:
                out.append(f'### {node.get_name()}\n\n'
                           + markdown_table(describe_parameters(node)) + '\n')
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return '\n'.join(out)
