"""A QP that OSQP takes long to solve to a tolerance it cannot reach, for tests of signals during a solve."""

from __future__ import annotations

import numpy as np
from scipy import sparse

from controller.control.qp_solver import OsqpSettings, SparseQP


def slow_qp(n: int, seed: int) -> SparseQP:
    """A random strictly convex QP of ``n`` variables with ``2 n`` box rows."""
    rng = np.random.default_rng(seed)
    m = sparse.random(n, n, density=0.05, random_state=rng)
    cost = sparse.triu(m @ m.T + sparse.eye(n)).tocsc()
    rows = sparse.vstack([sparse.eye(n), sparse.random(n, n, density=0.05, random_state=rng)]).tocsc()
    return SparseQP(cost, np.ones(n), rows, -np.ones(2 * n), np.ones(2 * n))


def unreachable_settings(max_iter: int) -> OsqpSettings:
    """OSQP's settings for a solve that runs until ``max_iter`` (or a signal) ends it."""
    return OsqpSettings(eps_abs=1e-15, eps_rel=0.0, max_iter=max_iter, check_termination=1)
