"""Row selection with a gather map, so backends can rewrite ``A`` values on a fixed pattern."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.qp import QP


class RowSelection:
    """``Ã = S A`` for signed row picks; ``values(A.data)`` gives ``Ã.data`` on its fixed pattern."""

    def __init__(self, A: sp.csc_matrix, rows: NDArray[np.int64], signs: NDArray[np.float64]) -> None:
        S = sp.csr_matrix((signs, (np.arange(rows.size), rows)), shape=(rows.size, A.shape[0]))
        tagged = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=np.float64), A.indices, A.indptr), shape=A.shape)
        At = (S @ tagged).tocsc()
        At.sort_indices()
        self.src = np.abs(At.data).astype(np.int64) - 1
        self.sign = np.sign(At.data)
        self.indices, self.indptr, self.shape = At.indices, At.indptr, At.shape

    def values(self, A_data: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.sign * A_data[self.src]

    def matrix(self, A_data: NDArray[np.float64]) -> sp.csc_matrix:
        return sp.csc_matrix((self.values(A_data), self.indices, self.indptr), shape=self.shape)


def equality_rows(qp: QP) -> NDArray[np.bool_]:
    """Rows that are equalities: as declared, else where ``lower == upper`` at setup."""
    return qp.equality.copy() if qp.equality is not None else (qp.lower == qp.upper)
