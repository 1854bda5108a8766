"""A module-level constant of a source file, read without importing the file (the benches take the tests'
bounds from the test files themselves, so that a bound is written once)."""

import ast
from pathlib import Path


def module_constant(path, name):
    """The literal value assigned to `name` at the top level of the Python file `path`, or None."""
    tree = ast.parse(Path(path).read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', None) == name for t in node.targets):
            return ast.literal_eval(node.value)
    return None
