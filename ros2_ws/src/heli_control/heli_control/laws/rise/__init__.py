"""The RISE/SDU law of the paper (heli_control.rise, heli_control.compiled_rise; docs/model.md) as a
registered law."""

from pathlib import Path

from heli_runtime.topics import CONTROLLER_STATE
from heli_runtime.wire import CONTROLLER_STATE_TYPE

from heli_control import compiled_rise, rise
from heli_control.laws.law import Law

LAW = Law(
    name='rise',
    description='the RISE-type law of the paper on the servo inputs, with the SDU sign matrix D',
    gain_names=('k', 'beta', 'alpha', 'windup_limit'),
    gain_rules=rise.gain_rules,
    declarations=rise.declarations,
    gains_type=rise.RiseGains,
    reference=rise.RiseController,
    compiled=compiled_rise.CompiledRiseController,
    internals=('e1', 'e2', 'e2_initial', 'integral_e2', 'pi', 'delta'),
    state_type=CONTROLLER_STATE_TYPE,
    state_topic=CONTROLLER_STATE,
    kernel=compiled_rise.kernel_axis,
    kernel_gains=compiled_rise.kernel_gains,
    kernel_state_rows=3,
    sources=(compiled_rise.__file__,),
    doc=Path(__file__).resolve().parent / 'README.md',
)
