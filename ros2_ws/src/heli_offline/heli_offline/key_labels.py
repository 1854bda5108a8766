"""Human labels with units for scenario key paths (`noise.snr_db` -> `signal-to-noise ratio per channel
[dB]`), for the axes and tables of reports. No ROS import.

A label is made from the declaration that checks the key (heli_runtime.config_schema.declarations_read
while the scenario is read): the first phrase of its description, the element of a per-axis or
per-channel list, and its unit (deg for a key written in degrees). A key no declaration reads (a model
constant, a key of a study file) keeps its path, a model constant named as such.
"""

import re

from heli_runtime.config_schema import declarations_read

from heli_offline.metrics import AXES
from heli_offline.scenario import scenario_from_mapping

CHANNELS = ('lon', 'lat', 'ped')
_INDEX = re.compile(r'^(.*?)\[(\d+)\]$')
# Where a description's first phrase ends.
_PHRASE_END = re.compile(r': |; | \(|, | \[|\. ')


def first_phrase(description, limit=60):
    """The description up to its first colon, semicolon, bracket or full stop, or comma after a dozen
    characters (a list like '|phi|, |theta| or |psi| ...' stays whole)."""
    end = len(description)
    for match in _PHRASE_END.finditer(description):
        if match.group() != ', ' or match.start() >= 12:
            end = match.start()
            break
    text = description[:end].strip()
    return text if len(text) <= limit else text[:limit - 3].rstrip() + '...'


def _element(path, description, index):
    names = CHANNELS if 'lon, lat, ped' in description else AXES if (
        path.startswith(('controller.', 'reference.')) or 'per axis' in description) else None
    return names[index] if names is not None and index < len(names) else f'element {index}'


def declared_keys(base_data):
    """{key path: (spec, factor)} of every key the scenario reader reads with a declared spec."""
    with declarations_read() as seen:
        scenario_from_mapping(dict(base_data))
    return dict(seen)


def key_label(path, declared):
    """The label of `path` (`controller.k[2]`, `model.c8`, `noise.snr_db`) from `declared_keys`."""
    match = _INDEX.match(path)
    base, index = (match.group(1), int(match.group(2))) if match else (path, None)
    if base in declared:
        spec, factor = declared[base]
        unit = 'deg' if factor is not None else spec.unit
        text = first_phrase(spec.description) or base
        if index is not None:
            text += f' ({_element(base, spec.description, index)})'
        return f'{text} [{unit}]' if unit else text
    if base.startswith('model.'):
        return f'model constant {path[len("model."):]}'
    return path


def key_labels(base_data, paths):
    """{path: label} for `paths`, read against the scenario mapping `base_data`."""
    declared = declared_keys(base_data)
    return {path: key_label(path, declared) for path in paths}
