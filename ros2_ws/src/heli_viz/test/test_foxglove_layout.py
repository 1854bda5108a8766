"""heli_viz.layout for a vehicle under a namespace: its stack's topics under it, the two global ones as they
are, a bad namespace refused in one line (the channels and the bag: test_live_server.py, test_vehicles.py)."""

import json
import subprocess
import sys

from heli_runtime.namespaces import NAMESPACE_RULE

from heli_viz import layout


def test_a_vehicle_s_layout_moves_the_stack_topics_under_its_namespace_only(tmp_path):
    root = layout.topics(layout.layout())
    vehicle = layout.topics(layout.layout('fleet/veh_2'))
    assert vehicle == sorted(t if t in layout.GLOBAL_TOPICS else f'/fleet/veh_2{t}' for t in root)
    assert layout.layout('/') == layout.layout('') == json.loads(layout.LAYOUT_FILE.read_text(encoding='utf-8'))
    out = tmp_path / 'veh1.json'
    done = subprocess.run([sys.executable, '-m', 'heli_viz.layout', '--namespace', 'veh1', '-o', str(out)],
                          capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stderr) == (0, f'wrote: {out}\n'), done.stderr
    assert json.loads(out.read_text(encoding='utf-8')) == layout.layout('/veh1')


def test_a_bad_namespace_is_refused_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / 'bad.json'
    done = subprocess.run([sys.executable, '-m', 'heli_viz.layout', '--namespace', '1abc', '-o', str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and not out.exists()
    assert done.stderr.splitlines() == [
        "error: --namespace: namespace '1abc': the name '1abc' starts with a digit; " + NAMESPACE_RULE]
