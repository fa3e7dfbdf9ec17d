"""The README's parameter reference matches the nodes' declarations."""

import os
import subprocess
import sys

import pytest

from robot_control_py import names, registry

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.ros
def test_readme_parameter_reference_is_in_sync():
    res = subprocess.run([sys.executable, os.path.join(ROOT, 'scripts', 'gen_param_reference.py'),
                          '--check'], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


@pytest.mark.ros
@pytest.mark.parametrize('entry', registry.NODES, ids=lambda e: e.name)
def test_every_node_declares_exactly_its_specs(entry, ros_context):
    """The reference is rendered from the specs: they must be what the node declares."""
    cls = entry.load()
    node = cls(context=ros_context, **({'start': False} if entry.name == names.SIM_NODE else {}))
    try:
        specs = {s.name: s for s in cls.parameter_specs()}
        declared = set(node._parameters) - {'use_sim_time', 'start_type_description_service'}
        assert declared == set(specs)
        for name, spec in specs.items():
            d = node.describe_parameter(name)
            assert (d.type, d.read_only, d.description) == (spec.type, spec.read_only,
                                                            spec.description), name
            assert d.additional_constraints == spec.constraints(), name
            value = node.params.value(name)
            assert value == ([] if spec.default is None else spec.default), name
    finally:
        node.destroy_node()
