"""`python -m heli_offline.kernels`: compile every numba kernel of the project into its cache. No ROS import.

The kernels use `cache=True` (heli_runtime.jit): the first process that needs one compiles it, seconds of
CPU per kernel, and every later one loads the machine code. `./heli setup` runs this after each workspace
build, so that the first `./heli run`, the nodes' first start and the test suite load the kernels instead of
compiling them (in the suite, several processes at once). It flies, for every registered law, on the
paper's scenario and on `realistic_servos` (ideal and modelled servos):

- a few ticks of the compiled offline core (`fast_simulation.run_fast`; `run_metrics` runs the same kernel);
- the nodes' compiled pieces, each of which compiles its kernels when it is made: the sensor noise's
  measurement (made with the scenario), the plant (`compiled_plant.make_plant`: RK4, the step loop, the
  servos) and the law's compiled controller.
"""

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from heli_control.laws.registry import LAWS
from heli_sim.compiled_plant import make_plant

from heli_offline import fast_simulation
from heli_offline.scenario import load_scenario

SCENARIOS = ('paper', 'realistic_servos')
WARM_UP_S = 0.01     # simulated seconds of each offline run: a few ticks compile the whole loop


def compile_for(name):
    """Compile (or load) every kernel a scenario `name` flies, for every registered law; returns what was
    flown."""
    flown = []
    for law in LAWS:
        scenario = load_scenario(name, {'controller.law': law, 'duration': WARM_UP_S})
        fast_simulation.run_fast(scenario)
        make_plant(scenario.model, scenario.disturbance, scenario.physics_rate, scenario.initial_state,
                   scenario.actuators)
        scenario.law.compiled(scenario.gains, scenario.control_period)
        flown.append(f'{law} on {name}')
    return flown


def compile_kernels(workers=None):
    """`compile_for` every scenario of SCENARIOS, one process each (at most `workers`, default one per CPU;
    their kernels are mostly distinct, the ideal and the modelled servos); returns what was flown."""
    workers = workers or min(len(SCENARIOS), os.cpu_count() or 1)
    if workers == 1:
        return [line for name in SCENARIOS for line in compile_for(name)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return [line for lines in pool.map(compile_for, SCENARIOS) for line in lines]


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m heli_offline.kernels', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(argv)
    started = time.perf_counter()
    flown = compile_kernels()
    print(f'numba kernels compiled or loaded in {time.perf_counter() - started:.1f} s ({", ".join(flown)})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
