"""The paper's attitude dynamics (docs/model.md) as the registered plant model `paper`: the Python
reference (model.py), its compiled right-hand side (compiled.py) and its constant sets (default.yaml, the
project's reading of the paper; paper_literal.yaml, the paper as printed)."""

from pathlib import Path

from heli_sim.models.paper import compiled, model
from heli_sim.models.plant_model import PlantModel

FOLDER = Path(__file__).resolve().parent

MODEL = PlantModel(
    name='paper',
    description="the paper's attitude model reduced to hover, with the errata resolved (docs/model.md)",
    folder=FOLDER,
    keys=model.MODEL_KEYS,
    from_mapping=lambda data, where: model.HelicopterModel(model.parameters_from_mapping(data, where)),
    rhs=compiled.rhs,
    kernel_arguments=compiled.model_arguments,
    sources=(compiled.__file__,),
    doc=FOLDER / 'README.md',
)
