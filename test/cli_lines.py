"""The ros2 CLI's command lines, as the docs write them: split and filled without the CLI.

``command_lines`` finds the ``ros2 ...`` commands of a Markdown file's code blocks (with
their continuation lines) and splits them as a POSIX shell does; ``fill`` sets a message
from the YAML of ``ros2 service call`` / ``topic pub`` / ``action send_goal`` the way
rosidl_runtime_py's ``set_message_fields`` does (the ros2 CLI is not on PyPI).
"""

import array
import importlib
import shlex

import numpy as np


def command_lines(text):
    """The ``ros2 ...`` commands of the code blocks of Markdown ``text``: (line, argv)."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        text = lines[i].strip()
        start = i
        if not text.startswith('ros2 ') or not lines[i].startswith('    '):
            i += 1
            continue
        while True:
            if text.endswith('\\'):
                i += 1
                text = text[:-1] + ' ' + lines[i].strip()
                continue
            try:
                argv = shlex.split(text, comments=True)
            except ValueError:          # an open quote: the command goes on
                i += 1
                text += '\n' + lines[i]
                continue
            break
        out.append((start + 1, argv))
        i += 1
    return out


def import_type(type_name):
    """The class of ``pkg/msg/Name`` (or srv, action)."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def fill(msg, values, where=""):
    """rosidl_runtime_py.set_message_fields, enough to tell a bad field or value."""
    assert isinstance(values, dict), f'{where}: {values!r} is not a mapping'
    types = msg.get_fields_and_field_types()
    for key, value in values.items():
        assert key in types, f'{where}: {type(msg).__name__} has no field {key}'
        field = getattr(msg, key)
        if isinstance(field, array.array):
            value = array.array(field.typecode, value)
        elif isinstance(field, np.ndarray):
            value = np.array(value, dtype=field.dtype)
        elif isinstance(field, list) and types[key].startswith('sequence<') and \
                '/' in types[key]:
            pkg, name = types[key][len('sequence<'):].rstrip('>').split(',')[0].split('/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            items = []
            for item in value:
                sub = cls()
                fill(sub, item, where)
                items.append(sub)
            value = items
        elif type(value) is not type(field):
            try:
                value = type(field)(value)
            except TypeError:
                sub = type(field)()
                fill(sub, value, where)
                value = sub
        setattr(msg, key, value)
