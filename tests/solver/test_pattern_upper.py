"""The upper triangle a symmetric solver is given is assembled from the element entries that
land there only, over several cell blocks and with prescribed dofs and ties: the same bits as
the full matrix's upper triangle."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from frde.solver.fem.assembly import SparsePattern


def test_upper_triangle_of_several_blocks_is_that_of_the_full_matrix(rng):
    ndof = 30
    edof = [rng.permutation(ndof)[:12].reshape(2, 6), rng.permutation(ndof)[:15].reshape(3, 5)]
    Ke = []
    for e in edof:
        A = rng.standard_normal((len(e), e.shape[1], e.shape[1]))
        Ke.append(A + A.transpose(0, 2, 1))
    red = np.arange(ndof)
    red[[3, 7]] = -1  # prescribed
    red[red >= 0] = np.arange((red >= 0).sum())
    red[[11, 12]] = red[10]  # a tie: three dofs, one unknown
    _, red[red >= 0] = np.unique(red[red >= 0], return_inverse=True)
    n = int(red.max()) + 1
    pattern = SparsePattern(edof, red, n)
    full = pattern.matrix(Ke)
    upper = pattern.matrix(Ke, upper=True)
    ref = sp.triu(full, format="csr")
    assert upper.has_sorted_indices
    assert np.array_equal(upper.indptr, ref.indptr) and np.array_equal(upper.indices, ref.indices)
    assert np.array_equal(upper.data, ref.data)  # bit for bit
    # and the full matrix is the independent sum T^T K T of the element matrices
    dense = np.zeros((n, n))
    for e, K in zip(edof, Ke, strict=True):
        for k in range(len(e)):
            r = red[e[k]]
            ok = r >= 0
            np.add.at(dense, np.ix_(r[ok], r[ok]), K[k][np.ix_(ok, ok)])  # repeats add up
    assert np.abs(full.toarray() - dense).max() < 1e-12
