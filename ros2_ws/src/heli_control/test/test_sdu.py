"""SDU decomposition g = S D U (paper eq. 11, docs/model.md, "SDU decomposition"): properties on random matrices, the
sign rule D_ii = sign(Delta_i / Delta_(i-1)), and the errors that name the failed leading minor."""

import dataclasses
import re

import numpy as np
import pytest

from heli_sim.models.registry import load_model

from heli_control.reference import SineReference
from heli_control.sdu import SDUError, ldu, leading_minors, sdu


def _random_matrices(count, min_pivot, seed):
    """`count` random square matrices of sizes 1..6 with no tiny leading minor.

    Entries are normal with a random overall scale (1e-4 .. 1e4), so that the relative tolerance of the
    decomposition is exercised too. "Tiny" is relative: a matrix with a pivot |Delta_k / Delta_(k-1)|
    below `min_pivot` times its largest entry is regenerated, and so is one with a pivot above
    1 / `min_pivot` times it (which means that Delta_(k-1) was tiny against Delta_k).
    """
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n = int(rng.integers(1, 7))
        g = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-4, 4)
        minors = leading_minors(g)
        ratios = minors / np.concatenate([[1.0], minors[:-1]])
        relative = np.abs(ratios) / np.max(np.abs(g))
        if np.min(relative) < min_pivot or np.max(relative) > 1.0 / min_pivot:
            continue
        out.append(g)
    return out


# Well-conditioned: no pivot below 0.1 of the largest entry. Here S D U must reproduce g to 1e-12.
RANDOM = _random_matrices(240, 0.1, seed=20240611)
# Harder: pivots down to 1e-3 of the largest entry (element growth up to ~1e3 without pivoting).
RANDOM_WIDE = _random_matrices(400, 1e-3, seed=31415)


def test_random_set_covers_every_size_and_both_signs():
    sizes = {g.shape[0] for g in RANDOM}
    assert sizes == {1, 2, 3, 4, 5, 6}
    assert len(RANDOM) >= 200
    # Both signs must occur on every position, or the sign rule below is not really tested.
    signs = np.array([np.sign(sdu(g).pivots) for g in RANDOM + RANDOM_WIDE if g.shape[0] == 6])
    assert np.all(np.any(signs > 0, axis=0)) and np.all(np.any(signs < 0, axis=0))


def _check_structure(g):
    """S symmetric positive definite, D = diag(+-1) with the sign rule, U unit upper triangular."""
    n = g.shape[0]
    res = sdu(g)
    s, d, u = res.s, res.d, res.u
    assert s.shape == d.shape == u.shape == (n, n)
    # S symmetric (exactly) and positive definite.
    assert np.array_equal(s, s.T)
    np.linalg.cholesky(s)  # raises LinAlgError if S is not positive definite
    assert np.all(np.linalg.eigvalsh(s) > 0)
    # D diagonal with +-1 entries.
    assert np.array_equal(d, np.diag(np.diag(d)))
    assert set(np.diag(d).tolist()) <= {1.0, -1.0}
    np.testing.assert_array_equal(res.d_diagonal, np.diag(d))
    # U unit upper triangular.
    scale_u = max(1.0, float(np.max(np.abs(u))))
    assert np.max(np.abs(np.tril(u, -1)), initial=0.0) <= 1e-13 * scale_u
    np.testing.assert_allclose(np.diag(u), np.ones(n), rtol=0, atol=1e-13 * scale_u)
    # D_ii = sign(Delta_i / Delta_(i-1)), Delta_0 = 1; the pivots are those ratios.
    minors = leading_minors(g)
    ratios = minors / np.concatenate([[1.0], minors[:-1]])
    np.testing.assert_array_equal(np.diag(d), np.sign(ratios))
    np.testing.assert_allclose(res.pivots, ratios, rtol=1e-8)
    return res


def _relative_residual(res, g):
    return np.linalg.norm(res.s @ res.d @ res.u - g) / np.linalg.norm(g)


@pytest.mark.parametrize('index', range(len(RANDOM)))
def test_sdu_properties_on_random_matrices(index):
    g = RANDOM[index]
    res = _check_structure(g)
    assert _relative_residual(res, g) <= 1e-12


def test_sdu_properties_on_harder_random_matrices():
    worst = 0.0
    for g in RANDOM_WIDE:
        res = _check_structure(g)
        worst = max(worst, _relative_residual(res, g))
    # Without pivoting, the accuracy of the factors degrades with element growth; it stays bounded.
    assert worst <= 1e-8


def test_ldu_factors():
    g = np.array([[2.0, 1.0, -1.0], [4.0, -1.0, 3.0], [-2.0, 5.0, 1.0]])
    lower, pivots, upper = ldu(g)
    np.testing.assert_allclose(lower @ np.diag(pivots) @ upper, g, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(np.triu(lower, 1), np.zeros((3, 3)))
    np.testing.assert_array_equal(np.diag(lower), np.ones(3))
    np.testing.assert_array_equal(np.tril(upper, -1), np.zeros((3, 3)))
    np.testing.assert_array_equal(np.diag(upper), np.ones(3))
    # By hand: Delta_1 = 2, Delta_2 = 2 * -1 - 1 * 4 = -6, Delta_3 = det(g) = -60.
    np.testing.assert_allclose(leading_minors(g), [2.0, -6.0, -60.0], rtol=1e-14)
    np.testing.assert_allclose(pivots, [2.0, -3.0, 10.0], rtol=1e-14)
    np.testing.assert_array_equal(sdu(g).d_diagonal, [1.0, -1.0, 1.0])


def test_known_2x2_decomposition():
    # g = [[1, 2], [3, 4]]: L = [[1, 0], [3, 1]], Lambda = (1, -2), U0 = [[1, 2], [0, 1]].
    # S = L |Lambda| L^T = [[1, 3], [3, 11]], D = diag(1, -1), L^-T = [[1, -3], [0, 1]],
    # D L^-T D = [[1, 3], [0, 1]], U = D L^-T D U0 = [[1, 5], [0, 1]]; S D U = [[1, 2], [3, 4]].
    res = sdu([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_allclose(res.s, [[1.0, 3.0], [3.0, 11.0]], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(res.d, np.diag([1.0, -1.0]))
    np.testing.assert_allclose(res.u, [[1.0, 5.0], [0.0, 1.0]], rtol=0, atol=1e-14)


def test_identity_and_negative_identity():
    res = sdu(np.eye(3))
    np.testing.assert_array_equal(res.s, np.eye(3))
    np.testing.assert_array_equal(res.d, np.eye(3))
    np.testing.assert_array_equal(res.u, np.eye(3))
    res = sdu(-np.eye(3))
    np.testing.assert_array_equal(res.s, np.eye(3))
    np.testing.assert_array_equal(res.d, -np.eye(3))
    np.testing.assert_array_equal(res.u, np.eye(3))


def _failed_minor(message):
    found = re.search(r'leading principal minor Delta_(\d+)\b', message)
    assert found, f'the message does not name a leading minor: {message!r}'
    return int(found.group(1))


@pytest.mark.parametrize('g, which', [
    ([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 1),
    ([[1.0, 2.0, 0.0], [2.0, 4.0, 1.0], [0.0, 1.0, 1.0]], 2),
    ([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]], 3),
    ([[0.0, 0.0], [0.0, 0.0]], 1),
    # Negligible relative to the largest entry, not exactly zero.
    ([[1e-12, 1.0], [1.0, 1.0]], 1),
])
def test_vanishing_leading_minor_is_named(g, which):
    with pytest.raises(SDUError) as info:
        sdu(g)
    message = str(info.value)
    assert _failed_minor(message) == which
    assert f'Delta_{which}' in message


def test_scale_invariance():
    # The negligibility test is relative: a tiny but well-conditioned matrix decomposes.
    g = np.array([[2.0, 1.0], [1.0, -3.0]]) * 1e-9
    res = sdu(g)
    np.testing.assert_array_equal(res.d_diagonal, [1.0, -1.0])
    assert np.linalg.norm(res.s @ res.d @ res.u - g) <= 1e-12 * np.linalg.norm(g)


@pytest.mark.parametrize('g', [np.ones((2, 3)), np.ones(3), np.ones((3, 3, 3)), 5.0])
def test_non_square_input_is_refused(g):
    with pytest.raises(SDUError, match='square'):
        sdu(g)


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_entry_is_refused_with_its_position(bad):
    g = np.eye(3)
    g[1, 2] = bad
    with pytest.raises(SDUError) as info:
        sdu(g)
    message = str(info.value)
    assert 'finite' in message
    assert '(1, 2)' in message


def test_sdu_error_is_a_value_error():
    assert issubclass(SDUError, ValueError)


@pytest.mark.parametrize('t', [0.0, 7.3, 15.7, 31.4, 47.1, 60.0, 88.8])
def test_default_model_input_gain_gives_published_sign_matrix(t):
    model = load_model('default')
    eta_r, eta_r_dot = SineReference().evaluate(t)[:2]
    res = sdu(model.input_gain(eta_r, eta_r_dot))
    np.testing.assert_array_equal(res.d, np.diag([1.0, -1.0, -1.0]))


@pytest.mark.parametrize('g, message', [
    ([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
     'SDU decomposition: leading principal minor Delta_1 is zero or negligible '
     '(pivot Delta_1/Delta_0 = 0, largest entry 1)'),
    ([[1.0, 2.0, 0.0], [2.0, 4.0, 1.0], [0.0, 1.0, 1.0]],
     'SDU decomposition: leading principal minor Delta_2 is zero or negligible '
     '(pivot Delta_2/Delta_1 = 0, largest entry 4)'),
    ([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]],
     'SDU decomposition: leading principal minor Delta_3 is zero or negligible '
     '(pivot Delta_3/Delta_2 = 0, largest entry 9)'),
    ([[0.0, 0.0], [0.0, 0.0]],
     'SDU decomposition: leading principal minor Delta_1 is zero (the matrix is zero)'),
])
def test_vanishing_leading_minor_message_names_the_pivot_ratio_and_the_scale(g, message):
    """The refusal names the failed minor Delta_k, the pivot as the ratio Delta_k/Delta_(k-1) with its
    value, and the largest entry of g; a zero matrix is refused as such."""
    with pytest.raises(SDUError) as info:
        sdu(g)
    assert str(info.value) == message


def test_empty_matrix_is_refused_as_zero():
    """A 0 x 0 matrix has no leading minor to decompose: it is refused like the zero matrix."""
    with pytest.raises(SDUError) as info:
        sdu(np.zeros((0, 0)))
    assert str(info.value) == 'SDU decomposition: leading principal minor Delta_1 is zero (the matrix is zero)'


def test_negligible_pivot_is_relative_to_the_largest_entry():
    """A pivot of 1e-7 beside entries of 1e4 (1e-11 of the largest entry, below rtol = 1e-10) is negligible,
    although 1e-7 is far above rtol itself."""
    with pytest.raises(SDUError) as info:
        sdu([[1e-7, 1e4], [1e4, 1.0]])
    assert str(info.value) == ('SDU decomposition: leading principal minor Delta_1 is zero or negligible '
                               '(pivot Delta_1/Delta_0 = 1e-07, largest entry 1e+04)')
    # 1e-5 is 1e-9 of the largest entry: kept.
    np.testing.assert_array_equal(sdu([[1e-5, 1e4], [1e4, 1.0]]).d_diagonal, [1.0, -1.0])


def test_pivot_exactly_at_the_tolerance_is_negligible():
    """`rtol` times the largest entry is itself negligible (the test is |pivot| <= rtol * scale): with
    rtol = 0.5 and largest entry 2, a pivot of 1 is refused and one of 1.25 is kept."""
    with pytest.raises(SDUError, match=r'Delta_1 is zero or negligible \(pivot Delta_1/Delta_0 = 1, largest entry 2\)'):
        ldu([[1.0, 2.0], [2.0, 1.0]], rtol=0.5)
    lower, pivots, upper = ldu([[1.25, 2.0], [2.0, 1.0]], rtol=0.5)
    np.testing.assert_allclose(pivots, [1.25, 1.0 - 2.0 * 2.0 / 1.25], rtol=1e-15)


def test_tall_matrix_is_refused_as_not_square():
    """More rows than columns is refused as well as more columns than rows, naming the shape."""
    with pytest.raises(SDUError) as info:
        sdu(np.ones((3, 2)))
    assert str(info.value) == 'SDU decomposition needs a square matrix, got shape (3, 2)'


def test_large_square_matrix_is_decomposed():
    """A 257 x 257 matrix (sizes compared by value, not by identity) decomposes: S D U = g."""
    n = 257
    g = 2.0 * np.eye(n) + 0.01 * np.triu(np.ones((n, n)), 1) - 0.01 * np.tril(np.ones((n, n)), -1)
    res = sdu(g)
    np.testing.assert_array_equal(res.d_diagonal, np.ones(n))
    assert np.linalg.norm(res.s @ res.d @ res.u - g) <= 1e-12 * np.linalg.norm(g)


def test_decomposition_is_immutable():
    """An SDU result is a frozen record: its factors cannot be rebound."""
    res = sdu(np.eye(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.s = np.zeros((2, 2))


def test_ldu_default_tolerance_refuses_a_zero_pivot():
    """ldu's own default (rtol = 1e-10) refuses a zero top-left entry, naming Delta_1."""
    with pytest.raises(SDUError) as info:
        ldu([[0.0, 1.0], [1.0, 1.0]])
    assert str(info.value) == ('SDU decomposition: leading principal minor Delta_1 is zero or negligible '
                               '(pivot Delta_1/Delta_0 = 0, largest entry 1)')
    with pytest.raises(SDUError, match=r'Delta_2 is zero or negligible \(pivot Delta_2/Delta_1 = 1e-11'):
        ldu([[1.0, 1.0], [1.0, 1.0 + 1e-11]])
