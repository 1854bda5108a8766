"""The study report: summary, then figures, then tables; every run's replay command in the page (the
click handler's table) equal to the one the study gives; axes labelled with meaning and unit; diverged
runs marked with a cross and their time; plotted data equal to the table. And the labels themselves."""

import base64
import json
import re

import numpy as np
import pytest

from heli_offline.key_labels import declared_keys, first_phrase, key_label
from heli_offline.scenario import resolve_scenario_path
from heli_runtime.config_schema import load_yaml_mapping

from heli_studies.study import run_study

SHORT = {'duration': 2.0, 'metrics.window': 1.0}
DRAWS = {'model.c8': {'relative': 20}, 'noise.snr_db': {'uniform': [40.0, 60.0]}, 'noise.seed': 'run_seed'}


@pytest.fixture(scope='module')
def compared(tmp_path_factory):
    """Two draws flown by the RISE/SDU law and by D = I (which diverges on every draw)."""
    return run_study({'kind': 'compare', 'seed': 3, 'runs': 2, 'set': SHORT, 'draws': DRAWS,
                      'variants': {'rise_sdu': {}, 'd_identity': {'controller.variant': 'd_identity'}}},
                     engine='serial', out=tmp_path_factory.mktemp('report') / 'cmp')


def _plots(html):
    """[(traces, layout)] of every plotly figure in the page, parsed from its Plotly.newPlot call."""
    decoder = json.JSONDecoder()
    plots = []
    for match in re.finditer(r'Plotly\.newPlot\(\s*"[^"]+",\s*', html):
        traces, end = decoder.raw_decode(html, match.end())
        layout, _ = decoder.raw_decode(html, re.compile(r',\s*').match(html, end).end())
        plots.append((traces, layout))
    return plots


def _values(data):
    """A trace's array: plotly writes numpy arrays as base64 typed arrays (bdata, dtype, shape)."""
    if isinstance(data, dict) and 'bdata' in data:
        array = np.frombuffer(base64.b64decode(data['bdata']), dtype=data['dtype'])
        shape = data.get('shape')
        return array.reshape([int(n) for n in str(shape).split(',')]) if shape else array
    return np.asarray(data)


def test_summary_then_figures_then_tables(compared):
    html = (compared.out_dir / 'report.html').read_text()
    assert html.startswith('<!DOCTYPE html>') and 'src="http' not in html and 'src="file' not in html
    places = [html.index(f'<h2 id="{name}">') for name in ('summary', 'figures', 'tables')]
    assert places == sorted(places)
    assert html.index('id="worst-runs"') > places[2]
    assert html.index('<img alt="distributions.png"') > places[1]


def test_every_run_replays_from_the_page(compared):
    html = (compared.out_dir / 'report.html').read_text()
    runs = json.loads(re.search(r'var runs = (\{.*?\});\n', html).group(1))
    table = compared.table
    assert sorted(int(i) for i in runs) == sorted(int(i) for i in table['index'])
    for worst in compared.summary['worst_runs']:
        assert runs[str(worst['index'])]['replay'] == worst['replay']
        assert runs[str(worst['index'])]['name'] == f"run {worst['index']} ({worst['variant']})"


def test_figure_data_are_the_table_and_diverged_runs_are_crosses(compared):
    html = (compared.out_dir / 'report.html').read_text()
    (ecdf, _), (against, _) = _plots(html)
    table = compared.table
    flown = table[~table['diverged'].astype(bool)]
    rise = [t for t in ecdf if t['name'] == 'rise_sdu']
    assert len(rise) == 3        # one curve per axis
    roll = rise[0]
    assert sorted(_values(roll['x'])) == sorted(flown[flown['variant'] == 'rise_sdu']['rms_e1_deg_roll'])
    assert _values(roll['y'])[-1] == 1.0
    assert sorted(_values(roll['customdata'])) == sorted(flown[flown['variant'] == 'rise_sdu']['index'])
    # D = I diverged on both draws: no ECDF point, a cross at each of its draws' values in every panel.
    assert all(len(_values(t['x'])) == 0 for t in ecdf if t['name'] == 'd_identity')
    crosses = [t for t in against if t['name'] == 'diverged']
    assert {t['marker']['symbol'] for t in crosses} == {'x'}
    assert len(crosses) == 2     # model.c8 and noise.snr_db (the seeds are not plotted against)
    diverged = table[table['diverged'].astype(bool)]
    marks = _values(crosses[0]['customdata'])
    assert sorted(marks[:, 0]) == sorted(diverged['index'])
    assert np.allclose(sorted(marks[:, 1]), sorted(diverged['divergence_time_s']))


def test_axes_and_drawn_values_labelled_with_meaning_and_unit(compared):
    html = (compared.out_dir / 'report.html').read_text()
    _, against = _plots(html)
    _, (_, layout) = _plots(html)
    titles = {layout[name]['title']['text'] for name in layout if name.startswith('xaxis')}
    assert titles == {'model constant c8', 'signal-to-noise ratio per channel [dB]'}
    assert '<td>model constant c8</td><td><code>model.c8</code></td>' in html


def test_diverged_worst_runs_are_marked_not_coloured(compared):
    html = (compared.out_dir / 'report.html').read_text()
    table = html[html.index('id="worst-runs"'):]
    table = table[:table.index('</table>')]
    first = compared.summary['worst_runs'][0]
    assert first['diverged'] and first['variant'] == 'd_identity'
    assert f'&#10005; diverged at {first["divergence_time_s"]:.4g} s' in table
    assert 'color' not in table and 'background' not in table
    assert table.count('<button class="copy" data-copy=') == len(compared.summary['worst_runs'])


@pytest.mark.parametrize('path, label', [
    ('noise.snr_db', 'signal-to-noise ratio per channel [dB]'),
    ('controller.k[2]', 'K (yaw) [servo units/rad]'),
    ('controller.beta[0]', 'beta (roll) [servo units/s]'),
    ('reference.amplitude_deg[1]', 'sine amplitude per axis (pitch) [deg]'),
    ('actuators.travel[0]', 'servo travel per channel (lon) [servo units]'),
    ('control_rate', 'control rate [Hz]'),
    ('model.rotor_speed', 'model constant rotor_speed'),
    ('grid.unknown', 'grid.unknown'),
])
def test_key_labels_come_from_the_declarations(path, label):
    declared = declared_keys(load_yaml_mapping(resolve_scenario_path('realistic_servos')))
    assert key_label(path, declared) == label


def test_first_phrase():
    assert first_phrase('K: diagonal of the linear gain, per axis') == 'K'
    assert first_phrase('|phi|, |theta| or |psi| beyond this, or a non-finite state') == \
        '|phi|, |theta| or |psi| beyond this'
    assert first_phrase('x' * 80) == 'x' * 57 + '...'
