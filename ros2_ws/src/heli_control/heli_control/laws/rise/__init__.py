"""The RISE/SDU law of the paper (README.md in this folder, docs/model.md): Python reference, compiled
kernel and gain declarations, registered as law `rise`."""

from pathlib import Path

from heli_runtime.topics import CONTROLLER_STATE
from heli_runtime.wire import CONTROLLER_STATE_TYPE

from heli_control.laws.law import Law
from heli_control.laws.rise import compiled, law

LAW = Law(
    name='rise',
    description='the RISE-type law of the paper on the servo inputs, with the SDU sign matrix D',
    gain_names=('k', 'beta', 'alpha', 'windup_limit'),
    gain_rules=law.gain_rules,
    declarations=law.declarations,
    gains_type=law.RiseGains,
    reference=law.RiseController,
    compiled=compiled.CompiledRiseController,
    internals=('e1', 'e2', 'e2_initial', 'integral_e2', 'pi', 'delta'),
    state_type=CONTROLLER_STATE_TYPE,
    state_topic=CONTROLLER_STATE,
    kernel=compiled.kernel_axis,
    kernel_gains=compiled.kernel_gains,
    kernel_state_rows=3,
    sources=(compiled.__file__,),
    doc=Path(__file__).resolve().parent / 'README.md',
)
