"""The Python example of README.md ("The law on the plant, without ROS") runs as printed and tracks.

The snippet is taken from README.md itself, so the page and the code cannot drift apart.
"""

import contextlib
import io
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[4] / 'README.md'
SECTION = '## The law on the plant, without ROS'
# The example's error after 20 s (roll, pitch, yaw; deg), eta_r - eta: what README.md prints rounded.
README_ERROR_DEG = (-0.00012950915469388182, 0.00042572400296115925, 0.019379419883393093)


def readme_example():
    text = README.read_text(encoding='utf-8')
    assert SECTION in text, f'{README}: no section {SECTION!r}'
    match = re.search(r'```python\n(.*?)```', text[text.index(SECTION):], re.S)
    assert match, f'{README}: no ```python block in {SECTION!r}'
    return match.group(1)


def test_readme_example_is_short_and_without_ros():
    code = readme_example()
    assert len(code.strip().splitlines()) <= 20
    assert 'rclpy' not in code and 'heli_msgs' not in code


def test_readme_example_tracks_the_reference():
    code = readme_example()
    namespace = {'__name__': 'readme_example'}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), 'exec'), namespace)
    plant, reference = namespace['plant'], namespace['reference']
    assert abs(plant.t - 20.0) < 1e-9
    error_deg = np.degrees(reference.evaluate(plant.t)[0] - plant.eta)
    # Deterministic (offline, seeded disturbance, no noise): pinned to a relative 1e-6, as the reference
    # figures are (docs/testing.md), the same in every run (2026-12-24); the reference's amplitudes are
    # 10, 15, 20 deg.
    np.testing.assert_allclose(error_deg, README_ERROR_DEG, rtol=1e-6, atol=0)
    assert tuple(namespace['d']) == (1.0, -1.0, -1.0)
    assert out.getvalue().startswith('error after 20 s, deg: [')


def test_docs_stand_on_their_own():
    """README and docs/ point only inside the repository: a clone has no ../shared, no MODEL.md."""
    pages = [README] + sorted((README.parent / 'docs').glob('*.md'))
    assert len(pages) > 1
    for page in pages:
        text = page.read_text(encoding='utf-8')
        for outside in ('../shared', 'MODEL.md', 'seeds/'):
            assert outside not in text, f'{page.name}: points to {outside}'
