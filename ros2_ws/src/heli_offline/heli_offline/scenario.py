"""Scenario files: everything that defines one closed-loop run, read strictly. No ROS import.

A scenario names the model, the rates, the reference, the noise, the disturbance and the controller
gains; the offline simulation, the ROS harness and the bag tools all take their configuration from it,
so the three agree by construction.
"""

import copy
import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from heli_control.laws.law import GainError
from heli_control.laws.registry import law_named, law_of_gain
from heli_control.reference import DEG, reference_from_parameters
from heli_control.sdu import SDUError, sdu
from heli_runtime.config_schema import ConfigError, Section, check_vector, load_yaml_mapping, resolve_named_file
from heli_runtime.param_schema import plain
from heli_sim.actuators import actuators_from_parameters
from heli_sim.disturbance import Disturbance, disturbance_from_parameters
from heli_sim.models.registry import load_model, resolve_model_path
from heli_sim.noise import SensorNoise, noise_from_parameters

from heli_offline.key_paths import set_key_path
from heli_offline.scenario_defaults import node_declarations, scenario_declarations

SCENARIOS_DIR = Path(__file__).resolve().parent.parent / 'config' / 'scenarios'
VARIANTS = scenario_declarations()['controller.variant'].choices
DEGREES_PER_RAD = 1.0 / DEG


def _angles(sec, key_deg, spec):
    """A vector of angles the scenario writes in degrees (`key_deg`), checked by the node parameter
    `spec` it becomes (its bounds in degrees), as radians; the declared radians when the key is left out
    (no round trip through degrees)."""
    if not sec.has(key_deg):
        return np.array(plain(spec.default), dtype=float)
    return np.array(sec.declared(key_deg, spec, factor=DEGREES_PER_RAD)) * DEG


@dataclass
class Scenario:
    name: str
    duration: float
    physics_rate: float
    control_rate: float
    model: object
    model_path: str
    initial_state: np.ndarray
    variant: str
    gains: object               # the law's gains object (Law.create_gains)
    d_source: str
    reference: object
    noise: SensorNoise
    noise_config: dict
    disturbance: Disturbance
    metrics_window: float
    divergence_limit_deg: float
    transport_delay_ticks: int = 0
    # The control law (heli_control.laws.law.Law): scenario key `controller.law`.
    law: object = None
    source: dict = field(default_factory=dict)
    # Single model constants replaced over the model file (scenario key `model: {base: ..., c8: ...}`).
    model_overrides: dict = field(default_factory=dict)
    # The servo model (heli_sim.actuators.ActuatorSpec): scenario section `actuators:`; None: ideal.
    actuators: object = None

    @property
    def substeps(self):
        return int(round(self.physics_rate / self.control_rate))

    @property
    def control_period(self):
        return 1.0 / self.control_rate

    @property
    def control_ticks(self):
        return int(round(self.duration * self.control_rate))

    def model_file(self):
        """The model as the plant node's `model` parameter: the model file's name or path, or, with
        model overrides, the path of a YAML file holding the overridden model (written once per content,
        in the temp directory, so that a node started in another process loads the same constants)."""
        if not self.model_overrides:
            return self.model_path
        return write_model_file(self.model)

    def describe(self):
        """Every parameter and seed of the run, for the metrics JSON and the bag metadata."""
        return {
            'name': self.name, 'duration': self.duration, 'physics_rate': self.physics_rate,
            'control_rate': self.control_rate, 'model': self.model.name, 'model_path': self.model_path,
            'model_parameters': {k: v for k, v in vars(self.model.p).items()},
            'model_overrides': dict(self.model_overrides),
            'initial_state': self.initial_state.tolist(), 'law': self.law.name, 'variant': self.variant,
            'gains': self.gains.describe(), 'd_source': self.d_source,
            'reference': self.reference.describe(), 'noise': {**self.noise_config, **self.noise.describe()},
            'disturbance': self.disturbance.describe(), 'metrics_window': self.metrics_window,
            'divergence_limit_deg': self.divergence_limit_deg,
            'transport_delay_ticks': self.transport_delay_ticks,
            **({} if self.actuators is None else {'actuators': self.actuators.describe()}),
        }


def resolve_scenario_path(name_or_path):
    return resolve_named_file(name_or_path, SCENARIOS_DIR, 'scenario')


def load_scenario(name_or_path='paper', overrides=None):
    """Read a scenario file and apply `overrides` ({'controller.variant': 'pid', ...}) before checking."""
    path = resolve_scenario_path(name_or_path)
    data = load_yaml_mapping(path)
    data = apply_overrides(data, overrides or {})
    try:
        return scenario_from_mapping(data, default_name=path.stem)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def apply_overrides(data, overrides):
    """A copy of `data` with each key path ({'controller.k[2]': 5.0, 'model.c8': 3.1, ...}) set; see
    heli_offline.key_paths for the grammar."""
    data = copy.deepcopy(data)
    for path, value in overrides.items():
        set_key_path(data, path, value)
    return data


def scenario_from_mapping(data, default_name='scenario'):
    plant, controller = node_declarations('plant_simulator'), node_declarations('rise_controller')
    own = scenario_declarations()
    top = Section(data, '')
    name = top.string('name', default_name)
    duration = top.declared('duration', own['duration'])
    physics_rate = top.declared('physics_rate', plant['physics_rate'])
    control_rate = top.declared('control_rate', controller['rate'])
    ratio = physics_rate / control_rate
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(f"key 'physics_rate' ({physics_rate:g}) must be an integer multiple of key "
                          f"'control_rate' ({control_rate:g}): the plant takes whole steps between ticks")
    model_name, model_overrides = _model_choice(top.raw('model', plant['model'].default))
    model = load_model(model_name, model_overrides)
    # A shipped model stays a name (portable parameter files); a user's file becomes an absolute path,
    # so that nodes started from another directory find it.
    model_path = model_name if model_name == model.name and '/' not in model_name and not model_name.endswith(
        ('.yaml', '.yml')) else str(resolve_model_path(model_name).resolve())
    initial_state = np.array(top.declared('initial_state', plant['initial_state']))
    # Control ticks between the controller's command and its application by the plant.
    transport_delay = top.declared('transport_delay_ticks', plant['command_delay_ticks'])

    ctrl = top.section('controller', {})
    law_key = ctrl.declared('law', own['controller.law'])
    try:
        law = law_named(law_key)
    except GainError as exc:
        raise ConfigError(f"key 'controller.law': {exc}") from None
    variant = ctrl.declared('variant', own['controller.variant'])
    rules = law.gain_rules()
    values = {name: ctrl.declared(name, rules[name]) for name in law.gain_names}
    d_value = ctrl.raw('d', 'auto')
    for key in ctrl.unread():
        owners = law_of_gain(key)
        if owners:
            raise ConfigError(f"key 'controller.{key}': a gain of law {', '.join(owners)}, not of law {law.name!r} "
                              f"(its gains: {', '.join(law.parameter_names)}), got {ctrl.raw(key)!r}")

    reference = _reference(top.section('reference', {}))
    if variant == 'd_identity':
        d, d_source = (1.0, 1.0, 1.0), 'variant d_identity'
    elif d_value == 'auto':
        d, d_source = d_from_model(model, reference), 'sdu of the model input gain at eta_r(0)'
    else:
        d, d_source = Section({'d': d_value}, 'controller').declared('d', controller['d']), 'scenario file'
    if variant == 'pid':
        if 'beta' not in law.gain_names:
            raise ConfigError(f"key 'controller.variant': 'pid' is the rise law with beta = 0, got law {law.name!r}")
        values['beta'] = (0.0, 0.0, 0.0)
    try:
        gains = law.create_gains({**values, 'd': d})
    except GainError as exc:
        raise ConfigError(f'controller: {exc}') from None
    ctrl.finish()

    noise, noise_config = _noise(top.section('noise', {}), reference, duration)
    disturbance = _disturbance(top.section('disturbance', {}))
    actuators = _actuators(top.section('actuators', None)) if top.has('actuators') else None
    met = top.section('metrics', {})
    window = met.declared('window', own['metrics.window'])
    limit_spec = plant['attitude_limit']
    limit = (met.declared('divergence_limit_deg', limit_spec, factor=DEGREES_PER_RAD)
             if met.has('divergence_limit_deg') else float(limit_spec.default.degrees))
    met.finish()
    top.finish()
    return Scenario(name=name, duration=duration, physics_rate=physics_rate, control_rate=control_rate,
                    model=model, model_path=model_path, initial_state=initial_state, variant=variant, gains=gains,
                    d_source=d_source, law=law, reference=reference, noise=noise, noise_config=noise_config,
                    disturbance=disturbance, metrics_window=window, divergence_limit_deg=limit,
                    transport_delay_ticks=transport_delay, source=data, model_overrides=model_overrides,
                    actuators=actuators)


def _model_choice(value):
    """`model:` is a model name or path, or a mapping {base: <name or path>, <constant>: value, ...}."""
    if isinstance(value, str):
        return value, {}
    if not isinstance(value, dict):
        raise ConfigError(f"key 'model': expected a model name, a path or a mapping with 'base', got {value!r}")
    base = value.get('base', 'default')
    if not isinstance(base, str):
        raise ConfigError(f"key 'model.base': expected a model name or path, got {base!r}")
    return base, {k: v for k, v in value.items() if k != 'base'}


def write_model_file(model):
    """Write `model`'s constants to <tmp>/heli-models/<hash>.yaml (once per content); returns the path."""
    values = {k: v for k, v in vars(model.p).items()}
    text = yaml.safe_dump(values, sort_keys=False)
    folder = Path(tempfile.gettempdir()) / 'heli-models'
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{values['name']}-{hashlib.sha256(text.encode()).hexdigest()[:16]}.yaml"
    if not path.exists():
        partial = path.with_suffix(f'.{os.getpid()}.part')
        partial.write_text(text, encoding='utf-8')
        os.replace(partial, path)
    return str(path)


def d_from_model(model, reference):
    """D of the SDU decomposition of g at the reference's starting point (docs/model.md: diag(1, -1, -1))."""
    eta_r, eta_r_dot = reference.evaluate(0.0)[:2]
    try:
        return tuple(sdu(model.input_gain(eta_r, eta_r_dot)).d_diagonal)
    except SDUError as exc:
        raise ConfigError(f"controller.d 'auto': the model's input gain g at eta_r(0) has no SDU "
                          f'decomposition: {exc}') from None


def _reference(sec):
    """The scenario's `reference:` section (angles in degrees) as reference_generator's parameters, each
    checked by the parameter's declaration, built by the node's own builder."""
    d = node_declarations('reference_generator')
    shape = sec.declared('shape', d['shape'])
    p = {'shape': shape}
    if shape == 'sine':
        p.update(amplitude=_angles(sec, 'amplitude_deg', d['amplitude']),
                 frequency=sec.declared('frequency', d['frequency']), phase=sec.declared('phase', d['phase']),
                 offset=_angles(sec, 'offset_deg', d['offset']))
    elif shape == 'smooth_step':
        p.update(final=_angles(sec, 'final_deg', d['final']), start=sec.declared('start', d['start']),
                 step_duration=sec.declared('duration', d['step_duration']),
                 initial=_angles(sec, 'initial_deg', d['initial']))
    else:
        p.update(value=_angles(sec, 'value_deg', d['value']))
    sec.finish()
    return reference_from_parameters(p)


def _noise(sec, reference, duration):
    d, own = node_declarations('sensor_noise'), scenario_declarations()
    seed = sec.declared('seed', d['seed'])
    # Message loss (fault injection) is a property of the ROS noise node; the offline loop has no
    # messages to lose and ignores it.
    loss = {'drop_fraction': sec.declared('drop_fraction', d['drop_fraction']),
            'drop_seed': sec.declared('drop_seed', d['drop_seed'])}
    if not sec.declared('enabled', own['noise.enabled']):
        sec.ignore_rest()   # the other keys keep their values for when noise is switched on again
        return noise_from_parameters('off', seed), {'enabled': False, **loss}
    if sec.has('sigma_eta_deg') or sec.has('sigma_eta_dot_deg'):
        if sec.has('snr_db'):
            raise ConfigError("keys 'noise.snr_db' and 'noise.sigma_*_deg' exclude each other: give one")
        s_eta = np.array(sec.declared('sigma_eta_deg', d['sigma_eta'], default=None, factor=DEGREES_PER_RAD)) * DEG
        s_rate = np.array(sec.declared('sigma_eta_dot_deg', d['sigma_eta_dot'], default=None,
                                       factor=DEGREES_PER_RAD)) * DEG
        sec.finish()
        return (noise_from_parameters('sigma', seed, sigma_eta=s_eta, sigma_eta_dot=s_rate),
                {'enabled': True, 'mode': 'sigma', **loss})
    snr = sec.declared('snr_db', d['snr_db'])
    sec.finish()
    return (noise_from_parameters('snr', seed, snr, reference.rms(duration)),
            {'enabled': True, 'mode': 'snr', 'snr_db': snr, **loss})


def _disturbance(sec):
    d, own = node_declarations('plant_simulator'), scenario_declarations()
    frequency = sec.declared('frequency', d['disturbance_frequency'])
    if sec.has('coefficients'):
        if sec.has('seed'):
            raise ConfigError("keys 'disturbance.seed' and 'disturbance.coefficients' exclude each other")
        raw = sec.raw('coefficients')
        if not isinstance(raw, list) or len(raw) != 3:
            raise ConfigError(f"key 'disturbance.coefficients': expected 3 rows of 2 numbers, got {raw!r}")
        spec = d['disturbance_coefficients']
        rows = [check_vector(r, f'disturbance.coefficients[{i}]', 2, spec.minimum, spec.maximum)
                for i, r in enumerate(raw)]
        sec.finish()
        return disturbance_from_parameters([c for row in rows for c in row], -1, frequency)
    if not sec.declared('enabled', own['disturbance.enabled']):
        sec.ignore_rest()
        return disturbance_from_parameters([0.0], -1, frequency)
    seed = sec.declared('seed', d['disturbance_seed'])
    sec.finish()
    return disturbance_from_parameters([0.0], seed, frequency)


def _actuators(sec):
    """The scenario's `actuators:` section (servo dynamics) as the plant node's `actuator_*` parameters,
    each checked by that parameter's declaration; None (ideal actuators) with `enabled: false`."""
    d, own = node_declarations('plant_simulator'), scenario_declarations()
    if not sec.declared('enabled', own['actuators.enabled']):
        sec.ignore_rest()
        return None
    p = {'actuators': True}
    for key in ('time_constant', 'rate_limit', 'travel', 'dead_band', 'mixer'):
        p[f'actuator_{key}'] = sec.declared(key, d[f'actuator_{key}'])
    sec.finish()
    return actuators_from_parameters(p)
