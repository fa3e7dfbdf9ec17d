"""The README's parameter reference matches the nodes' declarations."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.ros
def test_readme_parameter_reference_is_in_sync():
    res = subprocess.run([sys.executable, os.path.join(ROOT, 'scripts', 'gen_param_reference.py'),
                          '--check'], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
