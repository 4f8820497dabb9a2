import importlib.util

import pytest

from qpmpc.backends import available_backends

# Every installed backend that returns solutions at tight tolerances.
BACKENDS = [b for b in ("osqp", "clarabel", "piqp", "daqp") if b in available_backends()]
QPSOLVERS = [
    b for b in available_backends() if b.startswith("qpsolvers:") and b not in ("qpsolvers:scs", "qpsolvers:ecos")
]
HAS_CVXPY = importlib.util.find_spec("cvxpy") is not None

needs_cvxpy = pytest.mark.skipif(not HAS_CVXPY, reason="cvxpy not installed (extra: cvxpy)")
