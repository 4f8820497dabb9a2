"""Random MPC problems for the contract tests (hypothesis strategies and plain generators)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from qpmpc import ARXModel, MPCProblem, StepData


def random_problem(seed: int, *, ny: int = 2, nu: int = 2, nd: int = 1, lags: tuple[int, int, int] = (2, 2, 2),
                   N: int = 6, tracking: bool = False, rate: bool = False, hard_y: bool = False,
                   ltv: bool = False, inf_bounds: bool = True) -> tuple[MPCProblem, StepData]:
    """A strictly convex (R ≻ 0, ρ > 0) random MPC problem and one step of data."""
    rng = np.random.default_rng(seed)
    p, q, r = lags
    lead = (N,) if ltv else ()
    A = rng.uniform(-0.3, 0.3, (*lead, p, ny, ny)) / (p * ny)
    A[..., 0, :, :] += 0.6 * np.eye(ny)
    B = rng.uniform(-1, 1, (*lead, q, ny, nu))
    C = rng.uniform(-0.5, 0.5, (*lead, r, ny, nd))
    e = rng.uniform(-0.2, 0.2, (*lead, ny))
    model = ARXModel(A, B, C, e)
    G = rng.standard_normal((nu, nu))
    R = G @ G.T / nu + 0.1 * np.eye(nu)
    ns = int(rng.integers(1, ny + 1))
    soft = tuple(int(j) for j in rng.choice(ny, ns, replace=False))
    u_min = rng.uniform(-2.0, -0.5, (N, nu))
    u_max = rng.uniform(0.5, 2.0, (N, nu))
    y_lo = rng.uniform(-1.0, 0.0, (N, ns))
    y_hi = y_lo + rng.uniform(0.2, 1.5, (N, ns))
    if inf_bounds:
        u_min[:, 0] = -np.inf  # a whole column of absent sides
        y_hi[:, -1] = np.inf
    kw: dict[str, object] = {}
    if tracking:
        H = rng.standard_normal((ny, ny))
        kw["Q"] = H @ H.T / ny
    if rate:
        kw["du_min"] = -rng.uniform(0.5, 1.5, nu)
        kw["du_max"] = rng.uniform(0.5, 1.5, nu)
    if hard_y:
        kw["y_min"] = np.full(ny, -50.0)
        kw["y_max"] = np.full(ny, 50.0)
    pb = MPCProblem(model, N, soft, c_u=rng.uniform(-1, 1, (N, nu)), c_y=rng.uniform(-1, 1, (N, ny)), R=R,
                    gamma=rng.uniform(0.5, 5.0, (N, ns)), rho=rng.uniform(0.1, 2.0, (N, ns)),
                    u_min=u_min, u_max=u_max, y_lo=y_lo, y_hi=y_hi, **kw)
    data = random_step(pb, rng)
    return pb, data


def random_step(pb: MPCProblem, rng: np.random.Generator) -> StepData:
    m, N = pb.model, pb.horizon
    y_ref = rng.uniform(-1, 1, (N, m.ny)) if pb.Q is not None else None
    return StepData(
        y_past=rng.uniform(-1, 1, (m.p, m.ny)), u_past=rng.uniform(-0.5, 0.5, (max(m.q - 1, 1), m.nu)),
        d_past=rng.uniform(-1, 1, (m.r - 1, m.nd)), d_forecast=rng.uniform(-1, 1, (N, m.nd)),
        c_u=rng.uniform(-1, 1, (N, m.nu)), y_lo=pb.y_lo + rng.uniform(-0.2, 0.2, pb.y_lo.shape),
        y_hi=pb.y_hi + 0.3, y_ref=y_ref,
    )


@st.composite
def problems(draw: st.DrawFn) -> tuple[MPCProblem, StepData]:
    """Hypothesis strategy over sizes, lags, options and seeds."""
    seed = draw(st.integers(0, 2**31 - 1))
    ny = draw(st.integers(1, 3))
    nu = draw(st.integers(1, 3))
    nd = draw(st.integers(0, 2))
    lags = (draw(st.integers(1, 3)), draw(st.integers(1, 3)), draw(st.integers(1, 3)))
    N = draw(st.integers(1, 8))
    return random_problem(seed, ny=ny, nu=nu, nd=nd, lags=lags, N=N, tracking=draw(st.booleans()),
                          rate=draw(st.booleans()), hard_y=draw(st.booleans()), ltv=draw(st.booleans()))


def mpc_cost(pb: MPCProblem, data: StepData, u: np.ndarray, y: np.ndarray, s: np.ndarray) -> float:
    """The MPC objective written out directly (independent of the QP builder)."""
    N = pb.horizon
    c_u = pb.c_u if data.c_u is None else np.asarray(data.c_u)
    c_y = pb.c_y if data.c_y is None else np.asarray(data.c_y)
    gamma = pb.gamma if data.gamma is None else np.asarray(data.gamma)
    prev = np.vstack([np.asarray(data.u_past)[-1:], u[:-1]])
    du = u - prev
    J = float(np.sum(c_u * u) + np.sum(c_y * y) + np.einsum("ti,ij,tj->", du, pb.R, du))
    if pb.Q is not None:
        dev = y - np.asarray(data.y_ref)
        J += float(np.einsum("ti,tij,tj->", dev, pb.Q, dev))
    J += float(np.sum(gamma * s) + 0.5 * np.sum(pb.rho * s**2))
    assert u.shape == (N, pb.nu)
    return J
