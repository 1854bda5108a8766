"""Writes the files generated from the nodes' parameter declarations, or checks that they are current.

    python -m heli_bringup.generate_parameters           # rewrite them
    python -m heli_bringup.generate_parameters --check   # exit status 1 and the stale paths if any differ

Generated: heli_bringup/config/stack_realtime.yaml and stack_lockstep.yaml (the paper's scenario as
node parameters, heli_bringup.stack_parameters) and docs/parameters.md (one table per node, from
config/parameters/<node>.yaml of each package). test_parameter_declarations.py regenerates them in
memory and compares. No ROS import.
"""

import argparse
import sys
from pathlib import Path

from heli_control.laws.registry import LAWS
from heli_runtime.param_schema import declared

from heli_bringup.stack_parameters import STACK_NODES, parameter_file_text

BRINGUP = Path(__file__).resolve().parent.parent
REPO = BRINGUP.parents[2]
ALL_NODES = STACK_NODES + (('heli_bags', 'heli_recorder'), ('heli_viz', 'heli_foxglove'))
TIMINGS = ('realtime', 'lockstep')

STACK_FILE_HEADER = """\
# ROS parameters of the heli stack, {timing} mode: the paper's scenario (config/scenarios/paper.yaml)
# as heli_bringup.stack_parameters maps it, checked against each node's parameter declarations.
# Generated, do not edit: python -m heli_bringup.generate_parameters. SI units: rad, rad/s, Hz, s.
"""


def stack_file_path(timing):
    return BRINGUP / 'config' / f'stack_{timing}.yaml'


def stack_file_text(timing):
    from heli_offline.scenario import load_scenario
    return STACK_FILE_HEADER.format(timing=timing) + parameter_file_text(load_scenario('paper'), timing)


def _cell(text):
    return str(text).replace('|', '\\|')


def docs_text():
    lines = ['# Node parameters', '',
             'Generated from each node\'s declaration file `<package>/config/parameters/<node>.yaml` by',
             '`python -m heli_bringup.generate_parameters` (a test keeps this page current; do not edit it).',
             'The same files give the nodes\' descriptors (`ros2 param describe`) and checks, and the stack',
             'parameter files `heli_bringup/config/stack_<timing>.yaml`. "fixed at start-up": a run-time set is',
             'refused; an integer is accepted for a floating-point parameter. Every refusal names the',
             'parameter, the value and the rule.', '']
    sections = [(f'## {node}', declared(package, node)) for package, node in ALL_NODES]
    # After the controller: the gains each registered law adds to it when its `law` parameter names it.
    at = next(i for i, (_, decl) in enumerate(sections) if decl.node == 'rise_controller') + 1
    sections[at:at] = [(f'### rise_controller, law `{law.name}`', law.declarations()) for law in LAWS.values()]
    for title, decl in sections:
        intro = (f'`{decl.package}` executable `{decl.executable}`: {decl.description}.' if decl.executable else
                 f'The gains of {decl.description}, declared by the controller node when its `law` is '
                 f'`{decl.node}` (`heli_control/laws/{decl.node}/parameters.yaml`).')
        lines += [title, '', intro, '',
                  '| parameter | type | default | unit | rule | description |',
                  '|---|---|---|---|---|---|']
        for spec in decl.specs:
            lines.append('| ' + ' | '.join(_cell(c) for c in (
                f'`{spec.name}`', spec.type, f'`{spec.default_text()}`', spec.unit, spec.rule(),
                spec.description)) + ' |')
        lines.append('')
    return '\n'.join(lines)


def outputs():
    """{path: text} of every generated file."""
    files = {stack_file_path(timing): stack_file_text(timing) for timing in TIMINGS}
    files[REPO / 'docs' / 'parameters.md'] = docs_text()
    return files


def main(argv=None):
    parser = argparse.ArgumentParser(prog='generate_parameters', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--check', action='store_true', help='only compare; exit 1 if a file differs')
    opts = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        current = path.read_text(encoding='utf-8') if path.exists() else None
        if current == text:
            continue
        stale.append(path)
        if not opts.check:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding='utf-8')
    for path in stale:
        print(f"{'stale' if opts.check else 'wrote'}: {path}", file=sys.stderr)
    return 1 if opts.check and stale else 0


if __name__ == '__main__':
    sys.exit(main())
