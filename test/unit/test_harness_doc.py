"""docs/testing.md's example test is test/integration/test_harness_example.py, word for word."""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MARK = '<!-- example: test/integration/test_harness_example.py -->'


def test_the_documented_example_is_the_file_ci_runs():
    doc = open(os.path.join(ROOT, 'docs', 'testing.md')).read()
    assert MARK in doc
    block = re.match(r'\s*```python\n(.*?)```', doc.split(MARK, 1)[1], re.S)
    assert block, 'no python block after the example marker'
    example = open(os.path.join(ROOT, 'test', 'integration', 'test_harness_example.py')).read()
    assert block.group(1) == example, ('docs/testing.md and test_harness_example.py differ: '
                                       'copy the file into the doc')
