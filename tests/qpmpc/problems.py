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


#: families of the property test: the defaults above, and the cases that broke backends before
FAMILIES = ("definite", "psd", "ltv", "hard", "units", "extreme")


def property_problem(seed: int, family: str, *, max_horizon: int = 16) -> tuple[MPCProblem, StepData]:
    """A feasible random MPC problem of one family (feasible by construction: hard output
    bounds are placed around the trajectory of an input plan that meets the input and rate bounds).

    ``psd``: ``R`` absent or rank-deficient (a singular Hessian); ``ltv``: a time-varying model;
    ``hard``: hard output and rate bounds; ``units``: outputs in units 10²–10⁴ times smaller
    (same optimum up to scaling); ``extreme``: inputs, outputs and bounds around 1e3–1e6 (the reference still
    solves them).
    """
    if family not in FAMILIES:
        raise ValueError(f"family: expected one of {FAMILIES}, got {family!r}")
    rng = np.random.default_rng([seed, FAMILIES.index(family)])
    ny, nu, nd = int(rng.integers(1, 4)), int(rng.integers(1, 5)), int(rng.integers(0, 3))
    p, q, r = (int(v) for v in rng.integers(1, 4, 3))
    N = int(rng.integers(1, max_horizon + 1))
    ltv = family == "ltv" or (family in ("hard", "psd") and rng.random() < 0.3)
    lead = (N,) if ltv else ()
    A = rng.uniform(-0.3, 0.3, (*lead, p, ny, ny)) / (p * ny)
    A[..., 0, :, :] += rng.uniform(0.5, 0.95) * np.eye(ny)
    B = rng.uniform(-1, 1, (*lead, q, ny, nu))
    C = rng.uniform(-0.5, 0.5, (*lead, r, ny, nd))
    e = rng.uniform(-0.2, 0.2, (*lead, ny))
    scale = 10.0 ** -rng.uniform(2, 4) if family == "units" else 1.0  # y_new = scale · y
    big = 10.0 ** rng.uniform(3, 6) if family == "extreme" else 1.0
    model = ARXModel(A, B * scale, C * scale, e * scale)
    if family == "psd":
        kind = rng.integers(0, 2)
        if kind == 0 or nu == 1:
            R = None
        else:
            G = rng.standard_normal((nu, max(nu - 2, 1)))
            R = G @ G.T / nu  # rank-deficient
    else:
        G = rng.standard_normal((nu, nu))
        R = G @ G.T / nu + 0.1 * np.eye(nu)
    ns = int(rng.integers(0, ny + 1)) if family != "definite" else int(rng.integers(1, ny + 1))
    soft = tuple(int(j) for j in rng.choice(ny, ns, replace=False))
    rate = family == "hard" or rng.random() < 0.3
    box_shape = (1, nu) if rate else (N, nu)  # with rate bounds a constant box keeps the plan below feasible
    u_min = np.broadcast_to(rng.uniform(-2.0, -0.5, box_shape) * big, (N, nu)).copy()
    u_max = np.broadcast_to(rng.uniform(0.5, 2.0, box_shape) * big, (N, nu)).copy()
    if rng.random() < 0.3:
        u_min[:, 0] = -np.inf if family != "psd" else u_min[:, 0]  # a free input only with a definite Hessian
    data_rng = np.random.default_rng([seed, 99, FAMILIES.index(family)])
    y_past = data_rng.uniform(-1, 1, (model.p, ny)) * scale * big
    u_past = data_rng.uniform(-0.5, 0.5, (max(model.q - 1, 1), nu)) * big
    d_past = data_rng.uniform(-1, 1, (model.r - 1, nd))
    d = data_rng.uniform(-1, 1, (N, nd))
    kw: dict[str, object] = {}
    if rate:
        kw["du_min"] = -rng.uniform(0.3, 1.5, nu) * big
        kw["du_max"] = rng.uniform(0.3, 1.5, nu) * big
    # a plan within the input box and rate bounds, and the outputs it produces
    u_plan = np.empty((N, nu))
    prev = u_past[-1]
    for t in range(N):
        lo, hi = np.maximum(u_min[t], -2.0 * big), u_max[t]
        if rate:
            lo, hi = np.maximum(lo, prev + kw["du_min"]), np.minimum(hi, prev + kw["du_max"])  # type: ignore[operator]
        u_plan[t] = rng.uniform(lo, np.maximum(lo, hi)) if np.all(hi >= lo) else prev
        prev = u_plan[t]
    if rate and not np.all(np.isfinite(u_plan)):
        rate = False
    y_plan = model.simulate(y_past, u_past, d_past, u_plan, d)
    if family == "hard" or rng.random() < 0.2:
        margin = rng.uniform(0.05, 1.0) * scale * max(big, 1.0)
        kw["y_min"] = y_plan - margin - np.abs(y_plan) * 0.05
        kw["y_max"] = y_plan + margin + np.abs(y_plan) * 0.05
    if rng.random() < 0.3:
        H = rng.standard_normal((ny, ny))
        kw["Q"] = H @ H.T / ny / scale**2 if family != "psd" else np.zeros((ny, ny))
    if ns:
        y_lo = (y_plan[:, list(soft)] + rng.uniform(-0.5, 0.1, (N, ns)) * scale * big)
        y_hi = y_lo + rng.uniform(0.1, 1.0, (N, ns)) * scale * big
        if rng.random() < 0.3:
            y_hi[:, -1] = np.inf
        kw.update(y_lo=y_lo, y_hi=y_hi, gamma=rng.uniform(0.5, 5.0, (N, ns)) / scale,
                  rho=rng.uniform(0.0, 2.0, (N, ns)) / scale**2 if family != "psd" else np.zeros((N, ns)))
    pb = MPCProblem(model, N, soft, c_u=rng.uniform(-1, 1, (N, nu)), c_y=rng.uniform(-1, 1, (N, ny)) / scale,
                    R=R, u_min=u_min, u_max=u_max, **kw)
    y_ref = rng.uniform(-1, 1, (N, ny)) * scale * big if pb.Q is not None else None
    data = StepData(y_past=y_past, u_past=u_past, d_past=d_past, d_forecast=d, y_ref=y_ref)
    return pb, data


def hard_violation(pb: MPCProblem, data: StepData, u: np.ndarray, y: np.ndarray, eps: float) -> float:
    """Largest violation of a hard bound (input box, rate, output box) by the returned plan, in
    multiples of its tolerance ``eps·(1 + |bound|)``; ≤ 1 is within tolerance."""
    worst = 0.0
    prev = np.vstack([np.asarray(data.u_past)[-1:], u[:-1]])
    pairs = [(pb.u_min, u, pb.u_max)]
    if pb.du_min is not None:
        pairs.append((pb.du_min, u - prev, pb.du_max))
    if pb.y_min is not None:
        pairs.append((pb.y_min, y, pb.y_max))
    with np.errstate(invalid="ignore"):
        for lo, v, hi in pairs:
            lo, hi = np.asarray(lo), np.asarray(hi)
            for viol, b in ((lo - v, lo), (v - hi, hi)):
                ok = np.isfinite(b)
                if ok.any():
                    worst = max(worst, float(np.max(viol[ok] / (eps * (1.0 + np.abs(b[ok]))))))
    return worst


def property_configs() -> list[tuple[str, str]]:
    """Every installed backend in both forms."""
    from qpmpc.backends import available_backends

    return [(b, f) for b in available_backends() for f in ("sparse", "condensed")]


def property_reference(pb: MPCProblem, data: StepData):  # type: ignore[no-untyped-def]
    """cvxpy + Clarabel at 1e-10; cvxpy + PIQP where Clarabel fails (it calls some feasible
    problems with values ~1e5 infeasible). ``None`` when neither solves it."""
    import cvxpy

    from qpmpc import SolverOptions, Status
    from qpmpc.reference import CvxpyReference

    for solver in ("CLARABEL", "PIQP"):
        if solver not in cvxpy.installed_solvers():
            continue
        try:
            ref = CvxpyReference(pb, solver, SolverOptions(eps_abs=1e-10, eps_rel=1e-10)).solve(data)
        except Exception:  # noqa: BLE001 - a reference that fails is no reference
            continue
        if ref.status is Status.SOLVED:
            return ref
    return None


def judge(pb: MPCProblem, data: StepData, backend: str, form: str, ref, eps: float = 1e-6) -> tuple[str, str]:  # type: ignore[no-untyped-def]
    """Solve with ``backend``/``form`` at ``eps`` and judge the answer against ``ref``.

    Returns ``(verdict, detail)``; verdicts: ``"right"`` (solved and within tolerance),
    ``"wrong"`` (solved, but the relative objective gap exceeds ``10·eps`` or a hard bound is
    violated by more than ``10·eps·(1 + |bound|)``), ``"false_infeasible"``, ``"other"`` (an honest
    non-solved status: inaccurate, max_iterations, error, ...), ``"refused"`` (an option or
    problem the backend refuses by name).
    """
    from qpmpc import MPCSolver, SolverOptions, Status
    from qpmpc.errors import QPMPCError

    try:
        sol = MPCSolver(pb, backend, options=SolverOptions(eps_abs=eps, eps_rel=eps), form=form).solve(data)
    except QPMPCError as exc:
        return "refused", str(exc)[:120]
    if sol.status is Status.INFEASIBLE:
        return "false_infeasible", sol.message
    if sol.status is not Status.SOLVED:
        return "other", sol.status.value
    gap = abs(sol.objective - ref.objective) / max(1.0, abs(ref.objective))
    viol = hard_violation(pb, data, sol.u, sol.y, eps)
    if not np.isfinite(gap) or gap > 10 * eps or viol > 10.0:
        return "wrong", f"objective gap {gap:.2e}, hard-bound violation {viol:.1f}×eps(1+|b|)"
    return "right", ""
