"""flake8 on the project's own code (99 columns)."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_flake8_clean():
    paths = [os.path.join(ROOT, p) for p in ('src/robot_control_py', 'src/robot_sim_py',
                                             'scripts', 'test', 'benchmarks')]
    paths = [p for p in paths if os.path.exists(p)]
    res = subprocess.run([sys.executable, '-m', 'flake8', '--max-line-length', '99',
                          '--exclude', 'build,*.egg-info,__pycache__', *paths],
                         capture_output=True, text=True)
    assert res.returncode == 0, 'flake8 found problems:\n' + res.stdout + res.stderr
