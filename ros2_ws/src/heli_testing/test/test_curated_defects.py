"""The curated defects of `./heli mutants` stay applicable: each snippet occurs exactly once in its file,
each replacement changes it, the tests named exist, and the names are unique."""

from pathlib import Path

import pytest

from heli_testing.curated_defects import DEFECTS
from heli_testing.mutants import ROOT, apply

IDS = [d.name for d in DEFECTS]


def test_at_least_25_defects_with_unique_names():
    assert len(DEFECTS) >= 25
    assert len(set(IDS)) == len(IDS)


@pytest.mark.parametrize('defect', DEFECTS, ids=IDS)
def test_each_defect_applies_once_and_names_existing_tests(defect, tmp_path):
    text = (ROOT / defect.path).read_text(encoding='utf-8')
    assert text.count(defect.old) == 1, f'{defect.name}: snippet not found once in {defect.path}'
    assert defect.new != defect.old
    for test in defect.tests:
        assert (ROOT / test.split('::')[0]).is_file(), test
    copy = tmp_path / defect.path
    copy.parent.mkdir(parents=True)
    copy.write_text(text, encoding='utf-8')
    assert apply(defect, tmp_path) == text
    assert copy.read_text(encoding='utf-8') == text.replace(defect.old, defect.new)


def test_a_snippet_not_in_its_file_is_refused_by_name(tmp_path):
    defect = DEFECTS[0]._replace(old='no such text')
    target = tmp_path / defect.path
    target.parent.mkdir(parents=True)
    target.write_text('something else\n', encoding='utf-8')
    with pytest.raises(ValueError, match=f'defect {defect.name}: its snippet occurs 0 times in {defect.path}'):
        apply(defect, tmp_path)
    assert Path(target).read_text(encoding='utf-8') == 'something else\n'
