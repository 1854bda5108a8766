"""The generalised super-twisting law (README.md in this folder): Python reference, compiled kernel and gain
declarations, registered as law `super_twisting`."""

from pathlib import Path

from heli_control.laws.law import Law
from heli_control.laws.super_twisting import compiled, law

LAW = Law(
    name='super_twisting',
    description='the generalised super-twisting algorithm on e2, with the SDU sign matrix D',
    gain_names=law.GAIN_NAMES,
    gain_rules=law.gain_rules,
    declarations=law.declarations,
    gains_type=law.SuperTwistingGains,
    reference=law.SuperTwistingController,
    compiled=compiled.CompiledSuperTwistingController,
    internals=law.SuperTwistingController.INTERNALS,
    state_type='heli_msgs/msg/SuperTwistingState',
    state_topic='super_twisting_state',
    kernel=compiled.kernel_axis,
    kernel_gains=compiled.kernel_gains,
    kernel_state_rows=1,
    sources=(compiled.__file__,),
    doc=Path(__file__).resolve().parent / 'README.md',
)
