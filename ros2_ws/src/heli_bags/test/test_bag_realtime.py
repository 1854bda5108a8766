"""heli_regression on a real-time bag (conftest.py's 2 s real-time flight of heli_run): exactly zero at the
recorded gains, a difference with other gains (open loop), and one line for a bag that lacks a stream."""


import pytest

from heli_testing.bag_copies import copy_without

from heli_bags import regression


def test_a_realtime_bag_regresses_exactly_at_its_gains(realtime_bag):
    result = regression.run_regression(realtime_bag)
    assert result['timing'] == 'realtime' and result['law'] == 'rise', result
    assert result['max_abs_difference'] == {'delta_lon': 0.0, 'delta_lat': 0.0, 'delta_ped': 0.0}, result
    assert result['identical'] and result['ticks'] > 500 and result['not_replayed'] == 0, result
    # The plant holds its initial state until the controller answers promptly: one restart of t0 per held state.
    assert result['resets_replayed'] >= 1, result


def test_a_realtime_bag_with_other_gains_shows_the_difference_open_loop(realtime_bag, capfd):
    code = regression.main([str(realtime_bag), '--k', '5.6', '2.6', '9.5', '--tolerance', '1e-6'])
    out = capfd.readouterr().out
    assert code == 1 and 'gains given: K [5.6, 2.6, 9.5]' in out and 'open loop' in out, out
    diffs = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()
             if line.strip().startswith('delta_')}
    assert set(diffs) == {'delta_lon', 'delta_lat', 'delta_ped'} and all(d > 1e-3 for d in diffs.values()), out


def test_a_realtime_bag_without_measurements_is_refused_in_one_line(realtime_bag, tmp_path, capfd):
    path = copy_without(realtime_bag, tmp_path / 'no_measurements', drop={'/measured_state'})
    with pytest.raises(SystemExit) as exit_:
        regression.main([str(path)])
    err = capfd.readouterr().err
    assert exit_.value.code == 2
    assert err == (f'error: {path}: recorded in realtime without /measured_state (the measurements the commands '
                   'name), which the real-time replay needs\n'), err
