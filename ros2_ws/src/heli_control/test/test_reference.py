"""Reference trajectories (paper eq. 15, docs/model.md, "Reference"): analytic derivatives against finite
differences, C^3 joins of the smooth step, the paper's sine, and the input checks."""

import math

import numpy as np
import pytest

from heli_control.reference import DEG, SHAPES, ConstantReference, SineReference, SmoothStepReference, sampled_rms

H = 1e-5


def _fd_check(ref, times, scale):
    """Derivative k+1 of evaluate(t) against the central difference of derivative k, k = 0, 1, 2.

    `scale[k]` is the size of derivative k+1 (amplitude times frequency^(k+1)); the tolerance is 1e-6 of it.
    """
    for t in times:
        now = ref.evaluate(t)
        up = ref.evaluate(t + H)
        down = ref.evaluate(t - H)
        for k in range(3):
            fd = (up[k] - down[k]) / (2 * H)
            err = np.abs(fd - now[k + 1])
            assert np.all(err <= 1e-6 * scale[k]), (t, k, fd, now[k + 1])


def test_paper_sine_values():
    ref = SineReference()
    amp = np.array([10.0, 15.0, 20.0]) * DEG
    eta, rate, acc, jerk = ref.evaluate(0.0)
    np.testing.assert_array_equal(eta, np.zeros(3))
    np.testing.assert_allclose(rate, 0.1 * amp, rtol=1e-15)
    np.testing.assert_array_equal(acc, np.zeros(3))
    np.testing.assert_allclose(jerk, -0.001 * amp, rtol=1e-14)
    # w t = pi / 2: the peak.
    eta, rate, acc, jerk = ref.evaluate(5 * math.pi)
    np.testing.assert_allclose(eta, amp, rtol=1e-15)
    np.testing.assert_allclose(rate, 0.0, atol=1e-17)
    np.testing.assert_allclose(acc, -0.01 * amp, rtol=1e-14)
    # A general time, against the formula.
    t = 12.345
    eta, rate, acc, jerk = ref.evaluate(t)
    np.testing.assert_allclose(eta, amp * math.sin(0.1 * t), rtol=1e-15)
    np.testing.assert_allclose(rate, amp * 0.1 * math.cos(0.1 * t), rtol=1e-15)
    np.testing.assert_allclose(acc, -amp * 0.01 * math.sin(0.1 * t), rtol=1e-14)
    np.testing.assert_allclose(jerk, -amp * 0.001 * math.cos(0.1 * t), rtol=1e-14)


@pytest.mark.parametrize('frequency', [0.1, 2.0])
def test_sine_derivatives_match_finite_differences(frequency):
    amp = np.array([10.0, -15.0, 20.0]) * DEG
    ref = SineReference(amplitude=amp, frequency=frequency, phase=0.3, offset=np.array([1.0, 0.0, -2.0]) * DEG)
    a = float(np.max(np.abs(amp)))
    times = np.concatenate([np.linspace(0.0, 100.0, 57), [1e-3, 31.4159, 62.83]])
    _fd_check(ref, times, [a * frequency, a * frequency ** 2, a * frequency ** 3])


def test_sine_phase_and_offset():
    ref = SineReference(amplitude=(1.0, 2.0, 3.0), frequency=0.5, phase=0.25, offset=(0.1, 0.2, 0.3))
    t = 3.0
    eta, rate = ref.evaluate(t)[:2]
    np.testing.assert_allclose(eta, [0.1 + math.sin(1.75), 0.2 + 2 * math.sin(1.75), 0.3 + 3 * math.sin(1.75)],
                               rtol=1e-15)
    np.testing.assert_allclose(rate, np.array([1.0, 2.0, 3.0]) * 0.5 * math.cos(1.75), rtol=1e-15)


def test_sine_rms():
    ref = SineReference()
    rms_eta, rms_rate = ref.rms()
    amp = np.array([10.0, 15.0, 20.0]) * DEG
    np.testing.assert_allclose(rms_eta, amp / math.sqrt(2), rtol=1e-15)
    np.testing.assert_allclose(rms_rate, 0.1 * amp / math.sqrt(2), rtol=1e-15)
    # The sampled RMS over whole periods agrees with the formula.
    period = 2 * math.pi / 0.1
    s_eta, s_rate = sampled_rms(ref, 3 * period, rate=50.0)
    np.testing.assert_allclose(s_eta, rms_eta, rtol=2e-3)
    np.testing.assert_allclose(s_rate, rms_rate, rtol=2e-3)


STEP = dict(initial=np.array([1.0, -2.0, 0.0]) * DEG, final=np.array([6.0, 3.0, 10.0]) * DEG, start=1.0,
            duration=4.0)


def test_smooth_step_derivatives_match_finite_differences():
    ref = SmoothStepReference(**STEP)
    jump = float(np.max(np.abs(STEP['final'] - STEP['initial'])))
    start, dur = STEP['start'], STEP['duration']
    inside = np.linspace(start + 0.01, start + dur - 0.01, 61)
    # Near the joins, with the whole difference stencil on one side of them.
    near_ends = [start + 2e-5, start + 1e-4, start + 1e-3, start + dur - 2e-5, start + dur - 1e-4,
                 start + dur - 1e-3, start - 1e-3, start + dur + 1e-3, start + dur / 2]
    outside = [0.0, 0.5, start + dur + 2.0, 50.0]
    _fd_check(ref, np.concatenate([inside, near_ends, outside]),
              [jump / dur, jump / dur ** 2, jump / dur ** 3])


def test_smooth_step_is_c3_at_both_joins():
    ref = SmoothStepReference(**STEP)
    initial, final = STEP['initial'], STEP['final']
    start, end = STEP['start'], STEP['start'] + STEP['duration']
    jump = float(np.max(np.abs(final - initial)))
    eps = 1e-7
    for join, level in ((start, initial), (end, final)):
        at = ref.evaluate(join)
        left = ref.evaluate(join - eps)
        right = ref.evaluate(join + eps)
        np.testing.assert_allclose(at[0], level, rtol=0, atol=1e-15)
        for k in (1, 2, 3):
            np.testing.assert_array_equal(at[k], np.zeros(3))
        # Approaching the join from both sides: value and 3 derivatives continuous. Inside the blend the
        # k-th derivative vanishes like eps^(4-k).
        for side in (left, right):
            np.testing.assert_allclose(side[0], level, rtol=0, atol=1e-12 * jump)
            np.testing.assert_allclose(side[1], 0.0, atol=1e-12 * jump)
            np.testing.assert_allclose(side[2], 0.0, atol=1e-10 * jump)
            np.testing.assert_allclose(side[3], 0.0, atol=1e-6 * jump)


def test_smooth_step_shape():
    ref = SmoothStepReference(**STEP)
    initial, final = STEP['initial'], STEP['final']
    jump = final - initial
    mid = ref.evaluate(STEP['start'] + STEP['duration'] / 2)
    # s(1/2) = 1/2, s'(1/2) = 140/64, s''(1/2) = 0, s'''(1/2) = 840 * 1/4 * (1 - 5/2 + 5/4) = -52.5.
    np.testing.assert_allclose(mid[0], initial + 0.5 * jump, rtol=1e-15, atol=1e-17)
    np.testing.assert_allclose(mid[1], jump * (140 / 64) / 4.0, rtol=1e-14)
    np.testing.assert_allclose(mid[2], 0.0, atol=1e-17)
    np.testing.assert_allclose(mid[3], jump * -52.5 / 64.0, rtol=1e-14)
    # Monotone between the levels on every axis.
    values = np.array([ref.evaluate(t)[0] for t in np.linspace(0.0, 6.0, 601)])
    steps = np.diff(values, axis=0) * np.sign(jump)
    assert np.all(steps >= -1e-18)
    np.testing.assert_allclose(values[0], initial, atol=0)
    np.testing.assert_allclose(values[-1], final, atol=1e-15)
    # Long after the end: constant.
    late = ref.evaluate(1e4)
    np.testing.assert_allclose(late[0], final, atol=1e-15)
    for k in (1, 2, 3):
        np.testing.assert_array_equal(late[k], np.zeros(3))


def test_constant_reference():
    ref = ConstantReference((0.1, -0.2, 0.3))
    eta, rate, acc, jerk = ref.evaluate(42.0)
    assert eta.tolist() == [0.1, -0.2, 0.3]
    for v in (rate, acc, jerk):
        assert v.tolist() == [0.0, 0.0, 0.0]
    rms_eta, rms_rate = ref.rms()
    assert rms_eta.tolist() == [0.1, 0.2, 0.3] and rms_rate.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize('ref', [SineReference(), SmoothStepReference(), ConstantReference((0.1, 0.2, 0.3))])
def test_evaluate_returns_fresh_arrays(ref):
    first = ref.evaluate(2.0)
    copies = [a.copy() for a in first]
    for a in first:
        a += 1.0
    again = ref.evaluate(2.0)
    for a, b in zip(again, copies):
        np.testing.assert_array_equal(a, b)


def test_shapes_registry():
    assert SHAPES == {'sine': SineReference, 'smooth_step': SmoothStepReference, 'constant': ConstantReference}
    for shape, cls in SHAPES.items():
        assert cls().describe()['shape'] == shape


def test_describe_in_degrees():
    d = SineReference().describe()
    # Exactly as a scenario writes them: 15 deg in rad and back is 14.999999999999998 without rounding.
    assert d['amplitude_deg'] == [10.0, 15.0, 20.0] and d['offset_deg'] == [0.0, 0.0, 0.0]
    assert d['frequency'] == 0.1 and d['phase'] == 0.0
    d = SmoothStepReference().describe()
    assert d['final_deg'] == [5.0, 5.0, 10.0] and d['initial_deg'] == [0.0, 0.0, 0.0]
    assert ConstantReference(value=[0.1 * DEG, 15 * DEG, -7.3 * DEG]).describe()['value_deg'] == [0.1, 15.0, -7.3]
    assert d['start'] == 1.0 and d['duration'] == 4.0


def test_smooth_step_sampled_rms():
    ref = SmoothStepReference(final=(1.0, 2.0, 0.0), start=0.0, duration=1e-9, initial=(0.0, 0.0, 0.0))
    rms_eta, rms_rate = ref.rms(10.0)
    # A step at t = 0: the value is the final level at every sample after the first.
    np.testing.assert_allclose(rms_eta, np.sqrt(1000 / 1001) * np.array([1.0, 2.0, 0.0]), rtol=1e-12)
    np.testing.assert_array_equal(rms_rate, np.zeros(3))


@pytest.mark.parametrize('factory, field', [
    (lambda: SmoothStepReference(duration=0.0), 'duration'),
    (lambda: SmoothStepReference(duration=-1.0), 'duration'),
    (lambda: SmoothStepReference(duration=math.nan), 'duration'),
    (lambda: SmoothStepReference(start=math.nan), 'start'),
    (lambda: SmoothStepReference(final=(1.0, 2.0)), 'final'),
    (lambda: SmoothStepReference(initial=(0.0, math.inf, 0.0)), 'initial'),
    (lambda: SineReference(frequency=-1.0), 'frequency'),
    (lambda: SineReference(frequency=0.0), 'frequency'),
    (lambda: SineReference(frequency=math.nan), 'frequency'),
    (lambda: SineReference(frequency=True), 'frequency'),
    (lambda: SineReference(frequency='0.1'), 'frequency'),
    (lambda: SineReference(amplitude=(1.0, 2.0)), 'amplitude'),
    (lambda: SineReference(amplitude=(1.0, math.nan, 2.0)), 'amplitude'),
    (lambda: SineReference(amplitude='abc'), 'amplitude'),
    (lambda: SineReference(phase=math.nan), 'phase'),
    (lambda: SineReference(offset=(0.0, 0.0, math.nan)), 'offset'),
    (lambda: ConstantReference((1.0, 2.0, 3.0, 4.0)), 'value'),
    (lambda: sampled_rms(SineReference(), 0.0), 'duration'),
])
def test_bad_input_names_the_field(factory, field):
    with pytest.raises(ValueError) as info:
        factory()
    assert str(info.value).startswith(field + ':'), str(info.value)


@pytest.mark.parametrize('reference', [SineReference(amplitude=[0.1, -0.2, 0.3], frequency=0.5, phase=0.25,
                                                     offset=[0.0, 0.01, -0.02]),
                                       SmoothStepReference(final=[0.1, 0.2, 0.3], start=1.5, duration=2.0,
                                                           initial=[0.0, -0.1, 0.05]),
                                       ConstantReference(value=[0.05, -0.05, 0.5])], ids=lambda r: r.shape)
def test_reference_parameters_round_trip(reference):
    """The node's parameters of a reference build the same reference (the one builder, both ways)."""
    from heli_control.reference import reference_from_parameters, reference_parameters
    rebuilt = reference_from_parameters(reference_parameters(reference))
    assert type(rebuilt) is type(reference) and rebuilt.describe() == reference.describe()
    times = np.linspace(0.0, 5.0, 11)
    for a, b in zip(rebuilt.evaluate_many(times), reference.evaluate_many(times)):
        np.testing.assert_array_equal(a, b)


def test_an_unknown_shape_is_refused_by_name():
    from heli_control.reference import reference_from_parameters
    with pytest.raises(ValueError, match="parameter shape: expected sine, smooth_step or constant, got 'square'"):
        reference_from_parameters({'shape': 'square'})
