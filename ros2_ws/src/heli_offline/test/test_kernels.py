"""heli_offline.kernels, which `./heli setup` runs after each build: it flies every registered law on the
ideal and the modelled servos, and leaves the offline core's machine code of each in numba's cache."""

from pathlib import Path

from heli_control.laws.registry import LAWS

from heli_offline import fast_simulation, kernels


def test_every_law_on_both_scenarios_is_compiled_and_cached():
    flown = kernels.compile_kernels(workers=1)
    assert flown == [f'{law} on {name}' for name in kernels.SCENARIOS for law in LAWS]
    assert kernels.SCENARIOS == ('paper', 'realistic_servos')
    cached = {path.name.split('-')[0] for path in Path(fast_simulation.KERNEL_CACHE).glob('*.nbi')}
    assert {f'fast_simulation._run_chunk_{law}{servos}' for law in LAWS for servos in ('', '_actuated')} <= cached
