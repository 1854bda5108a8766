"""config/reference_figures.yaml, the one place of the deterministic figures, and docs/figures.md made
from it: the file has a row for every configuration of the figures table, each row's command-line
options give its scenario overrides, the generated table is in step, and the comparison the offline and
lockstep tests use does fail on a departure. (The runs themselves are pinned in test_offline_closed_loop
and test_stack_lockstep.)"""

import copy
from pathlib import Path

import pytest

from heli_offline.run_outputs import CliParser, add_scenario_arguments, overrides_from_args

from heli_testing import reference_figures

REPO = Path(__file__).resolve().parents[4]
DOCS = REPO / 'docs' / 'figures.md'


def test_every_configuration_of_the_table_has_a_row():
    rows = reference_figures.load_figures()
    assert [r['name'] for r in rows] == ['rise_500hz', 'rise_1khz', 'rise_200hz', 'rise_100hz', 'd_identity', 'pid',
                                         'super_twisting']
    for r in rows:
        m = r['metrics']
        assert set(m) == {'diverged', 'divergence_time_s', 'rms_e1_deg', 'max_abs_e1_deg', 'peak_abs_delta'}, r['name']
        assert set(m['rms_e1_deg']) == set(m['max_abs_e1_deg']) == {'roll', 'pitch', 'yaw'}
        assert set(m['peak_abs_delta']) == {'delta_lon', 'delta_lat', 'delta_ped'}
        assert m['diverged'] == (r['name'] == 'd_identity') == (m['divergence_time_s'] is not None)


@pytest.mark.parametrize('row', reference_figures.load_figures(), ids=lambda r: r['name'])
def test_the_options_of_a_row_give_its_overrides(row):
    """`./heli offline <options>` runs the row's scenario: the options column of docs/figures.md is right."""
    parser = CliParser(prog='heli_offline')
    add_scenario_arguments(parser)
    args = parser.parse_args(row['options'].split())
    assert overrides_from_args(args) == row['overrides']


def test_docs_figures_md_is_generated_from_the_yaml_file():
    expected = reference_figures.markdown(reference_figures.load_figures())
    assert DOCS.read_text(encoding='utf-8') == expected, \
        'docs/figures.md is out of step: python -m heli_testing.reference_figures --docs docs/figures.md'
    assert '| RISE, 500 Hz control | (none) | 0.00362 | 0.00901 | 0.04424 | 6.08 |' in expected
    assert '| D = I | `--variant d_identity` | diverges at t = 0.091 s |' in expected


def test_the_comparison_fails_on_a_departure_beyond_1e6():
    pinned = reference_figures.row('rise_500hz')['metrics']
    assert reference_figures.differences(copy.deepcopy(pinned), pinned) == []
    near = copy.deepcopy(pinned)
    near['rms_e1_deg']['yaw'] *= 1 + 5e-7
    assert reference_figures.differences(near, pinned) == []
    off = copy.deepcopy(pinned)
    off['rms_e1_deg']['yaw'] *= 1 + 2e-6
    off['peak_abs_delta']['delta_lon'] = None
    problems = reference_figures.differences(off, pinned)
    assert len(problems) == 2 and problems[0].startswith('rms_e1_deg.yaw: ') and '+2.00e-06' in problems[0]
    assert problems[1].startswith('peak_abs_delta.delta_lon: None')
    crashed = copy.deepcopy(pinned)
    crashed.update(diverged=True, divergence_time_s=0.5)
    assert reference_figures.differences(crashed, pinned)[:2] == [
        'diverged: True, pinned False', 'divergence_time_s: 0.5, pinned None']


def test_main_prints_the_table_and_writes_docs(tmp_path, capsys):
    assert reference_figures.main([]) == 0
    assert capsys.readouterr().out == DOCS.read_text(encoding='utf-8')
    out = tmp_path / 'figures.md'
    assert reference_figures.main(['--docs', str(out)]) == 0
    assert out.read_text(encoding='utf-8') == DOCS.read_text(encoding='utf-8')
