"""The shape of the house, read from the sources' import statements: no import circle among the product's
modules (imports inside functions counted too), no product module importing the test support package,
no Python logic in the message package, no product file over 400 lines, node shells of about 150."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]
TEST_SUPPORT = 'heli_testing'
LONGEST_FILE = 400
LONGEST_SHELL = 160


def _modules():
    """{dotted name: path} of every module of the packages' Python folders (tests and launch files out)."""
    found = {}
    for path in SRC.glob('*/*/**/*.py'):
        parts = path.relative_to(SRC).parts
        if parts[1] != parts[0] or 'test' in parts[1:-1]:
            continue
        found['.'.join(parts[1:]).removesuffix('.py').removesuffix('.__init__')] = path
    return found


def _imports(modules):
    """{module: the modules of `modules` it imports anywhere in its file}; `from pkg import sub` counts as
    an import of the submodule `pkg.sub`."""
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                subs = [f'{node.module}.{a.name}' for a in node.names if f'{node.module}.{a.name}' in modules]
                edges.update(subs if len(subs) == len(node.names) else [node.module, *subs])
        graph[name] = {e for e in edges if e in modules and e != name}
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, found, counter = {}, {}, set(), [], [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_circle():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []


def test_no_import_circle_and_no_product_module_imports_test_support():
    modules = _modules()
    graph = _imports(modules)
    product = [m for m in modules if not m.startswith(TEST_SUPPORT)]
    assert len(product) > 80, sorted(modules)
    assert _cycles({m: graph[m] for m in product}) == []
    assert [(m, n) for m in product for n in sorted(graph[m]) if n.startswith(TEST_SUPPORT)] == []


def test_the_message_package_holds_interfaces_only():
    assert [str(p) for p in (SRC / 'heli_msgs').rglob('*.py') if 'test' not in p.parts] == []


def test_product_files_and_node_shells_stay_short():
    product = {m: p for m, p in _modules().items() if not m.startswith(TEST_SUPPORT)}
    lines = {m: len(p.read_text(encoding='utf-8').splitlines()) for m, p in product.items()}
    assert {m: n for m, n in lines.items() if n > LONGEST_FILE} == {}
    shells = {m: n for m, n in lines.items() if m.endswith('_node')}
    assert len(shells) >= 4 and {m: n for m, n in shells.items() if n > LONGEST_SHELL} == {}, shells
