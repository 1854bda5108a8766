"""The compiled RK4 step (heli_sim.compiled_plant) against Plant.step: the same state to the last bit for
every model choice, a disturbance, a non-zero initial state and changing commands; and the choice
between the two that the plant node makes."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from heli_sim.compiled_plant import CompiledPlant, compilable, make_plant
from heli_sim.disturbance import Disturbance
from heli_sim.models.paper.model import HelicopterModel, every_choice
from heli_sim.models.registry import load_model
from heli_sim.plant import Plant


def _models():
    base = dataclasses.replace(load_model('default').p, rotor_speed=45.0)
    return [HelicopterModel(p) for p in every_choice(base)]


@pytest.mark.parametrize('model', _models(),
                         ids=lambda m: f'{m.p.rotor_speed_source}-{m.p.a33}-{m.p.m22}-{m.p.c_delta}')
def test_compiled_step_equals_the_python_step_bit_for_bit(model):
    disturbance = Disturbance.from_seed(7, frequency=3.0)
    initial = (0.05, -0.02, 0.3, 0.1, -0.2, 1.5)
    compiled = CompiledPlant(model, disturbance, 1000.0, initial)
    python = Plant(model, disturbance, 1000.0, initial)
    rng = np.random.default_rng(11)
    delta = np.zeros(3)
    for k in range(400):
        if k % 2 == 0:
            delta = rng.uniform(-0.2, 0.2, 3)   # a command held over two steps, as at 500 Hz control
        assert compiled.step(delta) == python.step(delta), k
        assert compiled.t == python.t
    compiled.reset()
    python.reset()
    assert compiled.x == python.x == initial and compiled.tick == 0


def test_make_plant_takes_the_compiled_step_where_it_can():
    model = load_model('default')
    plant, name = make_plant(model, Disturbance.none(), 500.0)
    assert isinstance(plant, CompiledPlant) and name == 'compiled RK4 (numba)' and plant.h == 1.0 / 500.0

    def gust(t):
        return (0.1, 0.0, 0.0)
    assert compilable(model, gust) == 'disturbance function: not a Disturbance (3x2 coefficients, frequency)'
    plant, name = make_plant(model, gust, 500.0)
    assert type(plant) is Plant and name == 'Python RK4'
    with pytest.raises(ValueError, match='CompiledPlant: disturbance function: not a Disturbance'):
        CompiledPlant(model, gust)


def test_the_step_is_compiled_when_the_plant_is_made():
    """A realtime plant must not stop in flight to compile: in a fresh process, the compiled step exists
    right after construction, before any step."""
    code = ('from heli_sim.compiled_plant import CompiledPlant, advance_steps, rk4_step\n'
            'from heli_sim.disturbance import Disturbance\n'
            'from heli_sim.models.registry import load_model\n'
            'assert not rk4_step.signatures and not advance_steps.signatures\n'
            "CompiledPlant(load_model('default'), Disturbance.none(), 1000.0)\n"
            'print(len(rk4_step.signatures), len(advance_steps.signatures))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '1 1'


def test_advance_is_the_steps_and_stops_at_the_first_beyond_the_limit():
    """advance(delta, n, limit): n steps as step() gives them, in both plants, bit for bit; a step whose
    attitude leaves the limit (or whose rates are not finite) is the last one taken, and it says so."""
    model, disturbance = load_model('default'), Disturbance.from_seed(3)
    initial = (0.05, -0.02, 0.3, 0.1, -0.2, 1.5)
    compiled, python, reference = (cls(model, disturbance, 1000.0, initial) for cls in (CompiledPlant, Plant, Plant))
    rng = np.random.default_rng(4)
    for k in range(150):
        delta = rng.uniform(-0.2, 0.2, 3)
        steps = 1 + k % 3
        for _ in range(steps):
            reference.step(delta)
        assert compiled.advance(delta, steps, 1.5) and python.advance(delta, steps, 1.5)
        assert compiled.x == python.x == reference.x and compiled.tick == python.tick == reference.tick, k
    # A servo step that turns the airframe over: both stop at the first step beyond 0.1 rad more.
    tilt = (3.0, 3.0, 3.0)
    limit = max(abs(v) for v in reference.x[:3]) + 0.1
    assert not compiled.advance(tilt, 10_000, limit) and not python.advance(tilt, 10_000, limit)
    assert compiled.x == python.x and compiled.tick == python.tick
    while max(abs(v) for v in reference.x[:3]) < limit:
        reference.step(tilt)
    assert compiled.x == reference.x and compiled.tick == reference.tick
    assert compiled.advance(tilt, 0, 0.4) is True        # no step: nothing left the limit
    nan = CompiledPlant(model, disturbance, 1000.0, (0.0, 0.0, 0.0, 0.0, float('nan'), 0.0))
    assert nan.advance((0.0, 0.0, 0.0), 5, 0.4) is False and nan.tick == 1
