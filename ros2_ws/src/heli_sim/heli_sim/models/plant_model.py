"""What a plant model gives the plant, the offline loop and the compiled core. No ROS import.

A model lives in a folder of its own under heli_sim/models: its dynamics as the Python reference (the
readable form, what the tests hold the compiled form to), its compiled right-hand side (numba, equal to the
reference bit for bit) and its constant sets, one YAML file each (a new set is just a new file in the
folder). It is registered once, in heli_sim.models.registry. The `PlantModel` record:

- `name`, `description`, `folder` (the constant sets: `constant_sets()`, {name: path}), `doc`;
- `from_mapping(data, where)`: the model object of one constant set (the mapping of its YAML file, checked;
  a ConfigError prefixed with `where` otherwise); it has `acceleration(...)` (the reference right-hand
  side the Python Plant integrates) and `dynamics` (this record's name);
- `keys`: the keys a constant set holds (what a scenario's `model: {base: ..., <key>: value}` may replace);
- `rhs`, `kernel_arguments(model)`: the compiled right-hand side and its arguments of one model object;
  `sources`: the files the compiled form is built from (the compiled kernels' caches are keyed on them).
"""

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class PlantModel:
    name: str
    description: str
    folder: Path
    keys: tuple
    from_mapping: object        # (data, where) -> model object
    rhs: object                 # the compiled right-hand side (numba)
    kernel_arguments: object    # (model object) -> the compiled kernels' view of its constants
    sources: tuple
    doc: Path

    def constant_sets(self):
        """{name: path} of the constant sets in the model's folder (its *.yaml files), sorted by name."""
        return {path.stem: path for path in sorted(Path(self.folder).glob('*.yaml'))}
