"""The whole-path NLP's sparse assembly (planning/solvers/path_nlp.py) against CasADi's own
block-diagonal and vertical stacking of the same matrices (independent code paths), on random
patterns: the fast pattern and gather code must give the same pattern and the same numbers."""

import casadi as ca
import numpy as np
import pytest

from nlpplan.planning.solvers import path_nlp


def _random_pattern(rng, rows, cols, density):
    dense = rng.uniform(size=(rows, cols)) < density
    r, c = np.nonzero(dense)
    return ca.Sparsity.triplet(rows, cols, r.tolist(), c.tolist())


@pytest.mark.parametrize("M, extra_rows, extra_cols", [(1, 0, 0), (7, 0, 0), (5, 3, 4), (40, 0, 39)])
def test_block_diagonal_is_casadis_diagcat_padded(M, extra_rows, extra_cols):
    rng = np.random.default_rng(M)
    block = _random_pattern(rng, 8, 6, 0.6)
    got = path_nlp._block_diagonal(block, M, 8 * M + extra_rows, 6 * M + extra_cols)
    want = ca.diagcat(*([block] * M))
    want = ca.vertcat(ca.horzcat(want, ca.Sparsity(8 * M, extra_cols)), ca.Sparsity(extra_rows, 6 * M + extra_cols))
    assert got.size() == (8 * M + extra_rows, 6 * M + extra_cols)
    assert got == want


@pytest.mark.parametrize("M, extra_cols, density", [(1, 0, 0.5), (6, 0, 0.3), (9, 8, 0.2), (30, 29, 0.05)])
def test_stacked_equals_the_vertcat_of_the_two_matrices(M, extra_cols, density):
    rng = np.random.default_rng(100 + M)
    n_cols = 6 * M + extra_cols
    top = path_nlp._block_diagonal(_random_pattern(rng, 8, 6, 0.7), M, 8 * M, n_cols)
    bottom_pattern = _random_pattern(rng, 3 * M + 2, n_cols, density)
    bottom = ca.DM(bottom_pattern, rng.normal(size=bottom_pattern.nnz()))
    values = ca.MX.sym("v", top.nnz())
    stacked = path_nlp._stacked(top, values, bottom)
    reference = ca.vertcat(ca.MX(top, values), ca.MX(bottom))
    assert stacked.sparsity() == reference.sparsity()
    x = rng.normal(size=top.nnz())
    got = ca.Function("got", [values], [stacked])(x)
    want = ca.Function("want", [values], [reference])(x)
    assert np.array_equal(np.array(got.nonzeros()), np.array(want.nonzeros()))
    # and against a dense hand stack
    dense_top = np.array(ca.DM(top, x))
    assert np.array_equal(np.array(ca.densify(got)), np.vstack([dense_top, np.array(ca.densify(bottom))]))
