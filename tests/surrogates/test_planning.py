"""SurrogatePredictor: a trained surrogate inside qpmpc's SQP, GDM and SLSQP planners."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

from qpmpc import ARXModel, Prediction, ProblemError, Status, StepData
from qpmpc.baselines import (
    GDMOptions,
    GDMSolver,
    SLSQPOptions,
    SLSQPSolver,
    objective_gradient,
)
from qpmpc.build import prediction_matrix
from qpmpc.problem import ResolvedStep
from qpmpc.sqp import Linearizable, SQPOptions, SQPSolver, mpc_objective

torch = pytest.importorskip("torch", reason="torch not installed (extra: torch)")

# surrogates (and the conftest helpers built on it) import torch: only after the skip above
from surrogates import (  # noqa: E402 (needs the torch skip above)
    NotFittedError,
    Surrogate,
    SurrogateConfig,
    SurrogateError,
    SurrogatePredictor,
    TrainConfig,
)

from .conftest import TINY, history  # noqa: E402 (needs the torch skip above)

KINDS = ["linear", "mlp", "lstm"]
N = 6


@pytest.fixture(scope="module")
def fitted_q1(tiny_ds):  # type: ignore[no-untyped-def]
    """Lags (1, 1, 1): qpmpc passes one row of u_past that the surrogate must ignore."""
    out = {}
    for kind in ("mlp", "lstm"):
        cfg = SurrogateConfig(kind, lags=(1, 1, 1), seed=2, predict_delta=(True, False), **TINY)
        out[kind] = Surrogate(cfg).fit(tiny_ds, TrainConfig(epochs=2, batch_size=64, progress=False))
    return out


def _point(ds, lags):  # type: ignore[no-untyped-def]
    return history(ds, 1, 6, lags, N)


def test_docstring_examples() -> None:
    import surrogates.planning

    result = doctest.testmod(surrogates.planning, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("kind", KINDS)
def test_rollout_equals_surrogate_predict(fitted, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted[kind]
    pred = SurrogatePredictor(s)
    assert isinstance(pred, Linearizable)
    assert pred.form == ("condensed" if kind == "lstm" else "sparse")
    args = _point(tiny_ds, s.config.lags)
    y = pred.rollout(*args)
    assert y.shape == (N, 2) and y.dtype == np.float64
    # Surrogate.predict runs the float32 network: equal to its precision
    np.testing.assert_allclose(y, s.predict(*args), rtol=1e-5, atol=1e-4)
    # the float64 rollout of the same network (Surrogate.prediction_matrix's y_bar): equal to rounding
    np.testing.assert_allclose(y, s.prediction_matrix(*args, mode="rev").y_bar, rtol=1e-12, atol=1e-9)
    # float32 arithmetic: close to the float64 rollout
    np.testing.assert_allclose(SurrogatePredictor(s, "float32").rollout(*args), y, rtol=1e-5, atol=1e-3)
    # longer histories: only the last p, q-1, r-1 rows count
    yp, up, dp, u, d = args
    longer = (np.vstack([yp[:1] + 5.0, yp]), np.vstack([up[:1] - 1.0, up]), np.vstack([dp[:1] + 3.0, dp]), u, d)
    np.testing.assert_array_equal(pred.rollout(*longer), y)


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_qpmpc_history_convention_with_q_equal_one(fitted_q1, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted_q1[kind]
    pred = SurrogatePredictor(s)
    assert pred.step_shapes() == {"y_past": (1, 2), "u_past": (1, 2), "d_past": (0, 1)}
    yp, _, dp, u, d = history(tiny_ds, 0, 4, (1, 1, 1), N)
    u_past = tiny_ds.u[0, 3:4]  # max(q-1, 1) = 1 row, as qpmpc.StepData passes it
    y = pred.rollout(yp, u_past, dp, u, d)
    np.testing.assert_allclose(y, s.predict(yp, u_past, dp, u, d), rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(y, s.predict(yp, u_past[:0], dp, u, d), rtol=1e-5, atol=1e-4)
    np.testing.assert_array_equal(pred.rollout(yp, None, None, u, d), y)  # nothing needed: None is fine
    lin = pred.linearize(yp, u_past, dp, u, d)
    assert isinstance(lin, Prediction if kind == "lstm" else ARXModel)


def _fd_jacobian(pred, args, h=1e-6):  # type: ignore[no-untyped-def]
    yp, up, dp, u, d = args
    G = np.empty((u.shape[0] * pred.ny, u.size))
    for k in range(u.size):
        e = np.zeros(u.size)
        e[k] = h
        e = e.reshape(u.shape)
        G[:, k] = ((pred.rollout(yp, up, dp, u + e, d) - pred.rollout(yp, up, dp, u - e, d)) / (2 * h)).ravel()
    return G


@pytest.mark.parametrize("kind", KINDS)
def test_linearize_matches_finite_differences(fitted, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted[kind]
    pred = SurrogatePredictor(s)
    args = _point(tiny_ds, s.config.lags)
    yp, up, dp, u, d = args
    y = pred.rollout(*args)
    lin = pred.linearize(*args)
    if kind == "lstm":
        assert isinstance(lin, Prediction)
        G = lin.G
        np.testing.assert_allclose((G @ u.ravel()).reshape(N, -1) + lin.psi, y, rtol=1e-12, atol=1e-9)  # exact at Ū
    else:
        assert isinstance(lin, ARXModel) and lin.time_varying and lin.horizon == N
        assert (lin.p, lin.q, lin.r) == s.config.lags
        np.testing.assert_allclose(lin.simulate(yp, up, dp, u, d), y, rtol=1e-12, atol=1e-9)  # exact at Ū
        G = prediction_matrix(lin, N)
    fd = _fd_jacobian(pred, args)
    scale = np.abs(G).max()
    np.testing.assert_allclose(G, fd, atol=1e-6 * scale)
    assert np.abs(G).max() > 0


@pytest.mark.parametrize("kind", KINDS)
def test_rollout_vjp_equals_G_transpose_gy(fitted, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted[kind]
    pred = SurrogatePredictor(s)
    args = _point(tiny_ds, s.config.lags)
    lin = pred.linearize(*args)
    G = lin.G if kind == "lstm" else prediction_matrix(lin, N)
    gy = np.random.default_rng(4).standard_normal((N, 2))
    with torch.no_grad():  # works inside no_grad too
        g = pred.rollout_vjp(*args, gy)
    assert type(g) is np.ndarray and g.shape == (N, 2) and g.dtype == np.float64
    np.testing.assert_allclose(g.ravel(), G.T @ gy.ravel(), rtol=1e-10, atol=1e-10 * np.abs(G).max())
    # no graph or gradient left on the network
    for prm in pred._module.parameters():
        assert not prm.requires_grad and prm.grad is None
    assert torch.is_grad_enabled()


def _problem(pred, **kw):  # type: ignore[no-untyped-def]
    """Heat a zone into [293, 297] K at minimal fan power (output 1) with an input move weight."""
    args = {"soft_outputs": (0,), "c_y": [0.0, 0.01], "R": np.diag([1e-3, 1.0]), "gamma": 10.0, "rho": 1.0,
            "u_min": [285.0, 0.0], "u_max": [313.0, 1.0], "y_lo": 293.0, "y_hi": 297.0}
    args.update(kw)
    return pred.make_problem(N, **args)


def _data(ds, lags):  # type: ignore[no-untyped-def]
    p, q, r = lags
    t = 8
    return StepData(y_past=ds.y[2, t - p + 1:t + 1], u_past=ds.u[2, t - max(q - 1, 1):t], d_past=ds.d[2, t - r + 1:t],
                    d_forecast=ds.d[2, t:t + N])


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_sqp_reaches_at_most_the_gdm_objective(fitted, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted[kind]
    pred = SurrogatePredictor(s)
    pb = _problem(pred)
    data = _data(tiny_ds, s.config.lags)
    u0 = np.tile([295.0, 0.5], (N, 1))
    form = "condensed" if kind == "lstm" else "sparse"
    res = SQPSolver(pb, pred, "clarabel", form=form, sqp=SQPOptions(max_iter=20)).solve(data, u_init=u0)
    gdm = GDMSolver(pb, pred).solve(data, u_init=u0)
    assert res.status is Status.SOLVED and gdm.status is Status.SOLVED
    assert all(b <= a for a, b in zip(res.objectives, res.objectives[1:]))  # monotone (line search)
    assert res.objective <= gdm.objective + 1e-9 * max(1.0, abs(gdm.objective))
    st = ResolvedStep.from_data(pb, data)
    assert np.all(res.u >= st.u_min) and np.all(res.u <= st.u_max)
    y = pred.rollout(st.y_past, st.u_past, st.d_past, res.u, st.d)
    np.testing.assert_array_equal(res.y, y)
    assert res.objective == pytest.approx(mpc_objective(pb, st, res.u, y), rel=1e-12)
    # the form follows the predictor when not given
    again = SQPSolver(pb, pred, "clarabel", sqp=SQPOptions(max_iter=20))
    assert again.form == form
    assert again.solve(data, u_init=u0).objective == pytest.approx(res.objective, rel=1e-9)


def test_sqp_trust_region_with_a_prediction_and_an_unbounded_input(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = fitted["lstm"]
    pred = SurrogatePredictor(s)
    pb = _problem(pred, u_min=[285.0, -np.inf], u_max=[np.inf, np.inf])
    data = _data(tiny_ds, s.config.lags)
    u0 = np.tile([295.0, 0.5], (N, 1))
    solver = SQPSolver(pb, pred, "clarabel", form="condensed", sqp=SQPOptions(max_iter=1, trust_radius=0.2))
    res = solver.solve(data, u_init=u0)
    assert res.status is Status.SOLVED and res.iterations == 1
    assert np.max(np.abs(res.u - u0)) <= 0.2 + 1e-6
    assert res.objective <= res.objectives[0]
    assert solver.solve(data).status is Status.SOLVED  # warm start: the shifted plan


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_baselines_use_rollout_vjp(fitted, tiny_ds, kind) -> None:  # type: ignore[no-untyped-def]
    s = fitted[kind]
    pred = SurrogatePredictor(s)
    calls = {"vjp": 0}
    vjp = pred.rollout_vjp

    def counting_vjp(*a):  # type: ignore[no-untyped-def]
        calls["vjp"] += 1
        return vjp(*a)

    def no_linearize(*a):  # type: ignore[no-untyped-def]
        raise AssertionError("the baselines should not linearise a model with rollout_vjp")

    pred.rollout_vjp = counting_vjp  # type: ignore[method-assign]
    pred.linearize = no_linearize  # type: ignore[method-assign]
    pb = _problem(pred)
    data = _data(tiny_ds, s.config.lags)
    u0 = np.tile([295.0, 0.5], (N, 1))
    gdm = GDMSolver(pb, pred, GDMOptions(iterations=5)).solve(data, u_init=u0)
    assert calls["vjp"] == 5 and gdm.objective <= gdm.objectives[0]
    sl = SLSQPSolver(pb, pred, SLSQPOptions(maxiter=5)).solve(data, u_init=u0)
    assert calls["vjp"] > 5 and sl.status in (Status.SOLVED, Status.MAX_ITERATIONS)
    assert sl.objective <= sl.objectives[0] + 1e-12
    # the gradient equals the one from the linearisation (objective_gradient's other path)
    st = ResolvedStep.from_data(pb, data)
    _, g, _ = objective_gradient(pb, pred, st, u0)
    del pred.linearize, pred.rollout_vjp  # back to the methods

    class NoVJP:
        rollout = staticmethod(pred.rollout)
        linearize = staticmethod(pred.linearize)

    _, g_lin, _ = objective_gradient(pb, NoVJP(), st, u0)
    np.testing.assert_allclose(g, g_lin, rtol=1e-9, atol=1e-9 * np.abs(g_lin).max())


def test_arx_skeleton_and_problem(fitted) -> None:  # type: ignore[no-untyped-def]
    for kind, s in fitted.items():
        pred = SurrogatePredictor(s)
        m = pred.arx_skeleton()
        assert isinstance(m, ARXModel) and not m.time_varying
        assert (m.ny, m.nu, m.nd, m.p, m.q, m.r) == (*s.sizes, *s.config.lags)
        assert (pred.output_names, pred.input_names, pred.disturbance_names) == (("T", "P"), ("TSup", "fan"), ("TOut",))
        pb = pred.make_problem(4, soft_outputs=(0,))
        assert pb.dense_coefficients and pb.model is m
        if kind == "linear":
            ref = s.to_arx()
            for a in "ABCe":
                np.testing.assert_allclose(getattr(m, a), getattr(ref, a), rtol=1e-12, atol=1e-12)
    pred = SurrogatePredictor(fitted["mlp"])
    with pytest.raises(SurrogateError, match="dense_coefficients: expected True"):
        pred.make_problem(4, dense_coefficients=False)
    with pytest.raises(SurrogateError, match="model: expected no model"):
        pred.make_problem(4, model=pred.arx_skeleton())


def test_linear_linearisation_is_the_arx_model(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = fitted["linear"]
    pred = SurrogatePredictor(s)
    args = _point(tiny_ds, s.config.lags)
    lin = pred.linearize(*args)
    assert lin is pred.linearize(*args)  # computed once per horizon
    ref = s.linearize(*args).model
    for a in "ABCe":
        np.testing.assert_allclose(getattr(lin, a), getattr(ref, a), rtol=1e-10, atol=1e-10)


def test_refit_is_picked_up(tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(tiny_ds, TrainConfig(progress=False))
    pred = SurrogatePredictor(s)
    args = _point(tiny_ds, (1, 1, 1))
    before = pred.rollout(*args)
    s.fit(tiny_ds, TrainConfig(progress=False, ridge=10.0))
    after = pred.rollout(*args)
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, s.predict(*args), rtol=1e-5, atol=1e-4)


def test_bad_input_raises_naming_the_field(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = fitted["mlp"]
    pred = SurrogatePredictor(s)
    yp, up, dp, u, d = _point(tiny_ds, s.config.lags)
    with pytest.raises(SurrogateError, match=r"u: expected shape \(rows, 2\), received \(6, 3\)"):
        pred.rollout(yp, up, dp, np.zeros((N, 3)), d)
    with pytest.raises(SurrogateError, match="y_past: expected at least 2 rows"):
        pred.rollout(yp[-1:], up, dp, u, d)
    with pytest.raises(SurrogateError, match="u_past: expected at least 2 rows"):
        pred.linearize(yp, up[-1:], dp, u, d)
    with pytest.raises(SurrogateError, match=r"d: expected 6 rows \(the horizon\), received 5"):
        pred.rollout(yp, up, dp, u, d[:-1])
    bad = d.copy()
    bad[2, 0] = np.nan
    with pytest.raises(SurrogateError, match="d: expected finite values"):
        pred.rollout(yp, up, dp, u, bad)
    with pytest.raises(SurrogateError, match="u: expected a numeric array"):
        pred.rollout(yp, up, dp, "abc", d)
    with pytest.raises(SurrogateError, match=r"gy: expected 6 rows \(the horizon\), received 4"):
        pred.rollout_vjp(yp, up, dp, u, d, np.zeros((4, 2)))
    with pytest.raises(SurrogateError, match="d_past: expected an array of at least 1 rows"):
        pred.rollout(yp, up, None, u, d)
    with pytest.raises(SurrogateError, match="surrogate: expected a fitted surrogates.Surrogate"):
        SurrogatePredictor(object())  # type: ignore[arg-type]
    with pytest.raises(NotFittedError):
        SurrogatePredictor(Surrogate(SurrogateConfig("mlp")))
    with pytest.raises(SurrogateError, match="dtype: expected 'float64' or 'float32', received 'float16'"):
        SurrogatePredictor(s, "float16")
    with pytest.raises(SurrogateError, match="lstm_mode"):
        SurrogatePredictor(s, lstm_mode="both")
    lstm = SurrogatePredictor(fitted["lstm"])
    with pytest.raises(ProblemError, match="form: expected 'condensed'"):
        SQPSolver(_problem(lstm), lstm, form="sparse")



# --------------------------------------------------------------- numpy derivatives (MLP, linear)
_DERIV_CASES = [  # (lags, predict_delta, normalization, randomised weights)
    ((2, 3, 2), (True, False), "standard", False),
    ((1, 1, 1), True, "minmax", False),
    ((1, 1, 1), False, "standard", True),
    ((3, 1, 2), (False, True), "minmax", True),
    ((1, 4, 1), True, "standard", True),
    ((2, 2, 3), False, "minmax", False),
]


def _randomised(s, seed):  # type: ignore[no-untyped-def]
    """``s`` with N(0, 0.8²) weights, larger than the initialisation's."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for prm in s.module_.net.parameters():
            prm.copy_(torch.randn(prm.shape, generator=g) * 0.8)
    return s


def _deriv_surrogate(tiny_ds, lags, delta, norm, randomise, kind="mlp"):  # type: ignore[no-untyped-def]
    cfg = SurrogateConfig(kind, lags=lags, seed=3, predict_delta=delta, normalization=norm, **TINY)
    s = Surrogate(cfg).fit(tiny_ds, TrainConfig(epochs=1, batch_size=64, progress=False))
    return _randomised(s, 7) if randomise else s  # larger weights: saturating tanh, far from linear


@pytest.mark.parametrize("lags, delta, norm, randomise", _DERIV_CASES)
def test_numpy_linearisation_equals_torch_ltv_arx(tiny_ds, lags, delta, norm, randomise) -> None:  # type: ignore[no-untyped-def]
    from surrogates.linearize import ltv_arx

    s = _deriv_surrogate(tiny_ds, lags, delta, norm, randomise)
    pred = SurrogatePredictor(s)
    assert pred.derivatives == "numpy"
    args = pred._args(*history(tiny_ds, 1, 7, lags, N))
    ref = ltv_arx(pred._module, *args)
    lin = pred.linearize(*args)
    assert isinstance(lin, ARXModel) and lin.horizon == N and (lin.p, lin.q, lin.r) == lags
    for a in "ABCe":
        x, y = getattr(lin, a), getattr(ref.model, a)
        assert x.shape == y.shape and x.dtype == np.float64
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(y).max()))
    y_bar = pred.rollout(*args)
    np.testing.assert_allclose(y_bar, ref.y_bar, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(lin.simulate(*args), y_bar, rtol=1e-12, atol=1e-9)  # exact at Ū
    # the torch path is still there and gives the same model
    slow = SurrogatePredictor(s, derivatives="torch").linearize(*args)
    for a in "ABCe":
        np.testing.assert_allclose(getattr(lin, a), getattr(slow, a), rtol=1e-10, atol=1e-10)
    # central differences of the (numpy) rollout
    G = prediction_matrix(lin, N)
    fd = _fd_jacobian(pred, args)
    np.testing.assert_allclose(G, fd, atol=1e-6 * np.abs(G).max())
    # and the disturbance and output-history blocks, by central differences too
    yp, up, dp, u, d = args
    h = 1e-6
    dy = np.zeros_like(yp)
    dy[-1, 0] = h
    fd_y = (pred.rollout(yp + dy, up, dp, u, d) - pred.rollout(yp - dy, up, dp, u, d))[0] / (2 * h)
    np.testing.assert_allclose(lin.A[0, 0, :, 0], fd_y, atol=1e-6 * max(1.0, np.abs(fd_y).max()))
    dd = np.zeros_like(d)
    dd[0, 0] = h
    fd_d = (pred.rollout(yp, up, dp, u, d + dd) - pred.rollout(yp, up, dp, u, d - dd))[0] / (2 * h)
    np.testing.assert_allclose(lin.C[0, 0, :, 0], fd_d, atol=1e-6 * max(1.0, np.abs(fd_d).max()))


@pytest.mark.parametrize("lags, delta, norm, randomise", _DERIV_CASES)
def test_numpy_rollout_vjp_equals_torch(tiny_ds, lags, delta, norm, randomise) -> None:  # type: ignore[no-untyped-def]
    s = _deriv_surrogate(tiny_ds, lags, delta, norm, randomise)
    args = history(tiny_ds, 1, 7, lags, N)
    gy = np.random.default_rng(5).standard_normal((N, 2))
    fast, slow = SurrogatePredictor(s), SurrogatePredictor(s, derivatives="torch")
    g, ref = fast.rollout_vjp(*args, gy), slow.rollout_vjp(*args, gy)
    assert type(g) is np.ndarray and g.shape == (N, 2) and g.dtype == np.float64
    np.testing.assert_allclose(g, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    G = prediction_matrix(fast.linearize(*args), N)
    np.testing.assert_allclose(g.ravel(), G.T @ gy.ravel(), rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_numpy_derivatives_of_a_linear_surrogate_and_in_float32(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    from surrogates.linearize import ltv_arx

    lin_s = fitted["linear"]
    args = _point(tiny_ds, lin_s.config.lags)
    gy = np.random.default_rng(6).standard_normal((N, 2))
    fast, slow = SurrogatePredictor(lin_s), SurrogatePredictor(lin_s, derivatives="torch")
    np.testing.assert_allclose(fast.rollout_vjp(*args, gy), slow.rollout_vjp(*args, gy), rtol=1e-10, atol=1e-10)
    ref = ltv_arx(fast._module, *fast._args(*args)).model
    for a in "ABCe":  # linear: the numpy Jacobian (no hidden layer) is the ARX model too
        np.testing.assert_allclose(getattr(fast._ltv_arx(*fast._args(*args, centered=True)), a), getattr(ref, a),
                                   rtol=1e-10, atol=1e-9)
    # float32 arithmetic: close to float64 and to the float32 torch path
    s = fitted["mlp"]
    p32, t32 = SurrogatePredictor(s, "float32"), SurrogatePredictor(s, "float32", derivatives="torch")
    p64 = SurrogatePredictor(s)
    l32, lt32, l64 = p32.linearize(*args), t32.linearize(*args), p64.linearize(*args)
    for a in "ABCe":
        x = getattr(l32, a)
        assert x.dtype == np.float64
        scale = np.abs(getattr(l64, a)).max()
        np.testing.assert_allclose(x, getattr(lt32, a), atol=1e-4 * scale)
        np.testing.assert_allclose(x, getattr(l64, a), atol=1e-3 * scale)
    g32 = p32.rollout_vjp(*args, gy)
    assert g32.dtype == np.float64
    np.testing.assert_allclose(g32, p64.rollout_vjp(*args, gy), atol=1e-3 * np.abs(g32).max())


def test_derivatives_option_and_network_check(tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = _deriv_surrogate(tiny_ds, (1, 1, 1), True, "standard", False)
    with pytest.raises(SurrogateError, match="derivatives: expected 'numpy' or 'torch', received 'jax'"):
        SurrogatePredictor(s, derivatives="jax")
    s.module_.net.net[1] = torch.nn.ReLU()  # not what the folded-layer paths compute
    with pytest.raises(SurrogateError, match=r"expected a Linear/Tanh chain .*'ReLU'"):
        SurrogatePredictor(s)


def test_forward_pass_reuse_is_exact_and_safe(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    """linearize/rollout_vjp reuse the last rollout's activations only for byte-identical inputs."""
    s = fitted["mlp"]
    args = _point(tiny_ds, s.config.lags)
    yp, up, dp, u, d = (a.copy() for a in args)
    gy = np.random.default_rng(8).standard_normal((N, 2))
    def fresh() -> SurrogatePredictor:
        return SurrogatePredictor(s)

    ref_lin, ref_g, ref_y = fresh().linearize(*args), fresh().rollout_vjp(*args, gy), fresh().rollout(*args)
    pred = fresh()
    y = pred.rollout(yp, up, dp, u, d)
    y += 100.0  # the caller owns the returned array: the kept pass is not touched
    lin = pred.linearize(yp, up, dp, u, d)
    for a in "ABCe":
        np.testing.assert_array_equal(getattr(lin, a), getattr(ref_lin, a))
    np.testing.assert_array_equal(pred.rollout_vjp(yp, up, dp, u, d, gy), ref_g)
    np.testing.assert_array_equal(pred.rollout(yp, up, dp, u, d), ref_y)
    u[2, 1] += 0.25  # changed in place: a new pass
    np.testing.assert_array_equal(pred.linearize(yp, up, dp, u, d).B, fresh().linearize(yp, up, dp, u, d).B)
    np.testing.assert_array_equal(pred.rollout(yp, up, dp, u, d), fresh().rollout(yp, up, dp, u, d))
    yp[-1, 0] -= 1.0
    np.testing.assert_array_equal(pred.rollout_vjp(yp, up, dp, u, d, gy), fresh().rollout_vjp(yp, up, dp, u, d, gy))
    assert not np.array_equal(pred.rollout(*args), pred.rollout(yp, up, dp, u, d))
    pred.rollout(*args)
    kept = pred._last_forward
    pred.forget_last_pass()  # the next call computes its own pass, with the same result
    assert pred._last_forward is None
    np.testing.assert_array_equal(pred.rollout(*args), ref_y)
    assert pred._last_forward is not kept


# ------------------------------------------------------------------------- numpy derivatives (LSTM)
_LSTM_CASES = [  # (lags, predict_delta, normalization, randomised weights, dec_layers)
    ((2, 3, 2), (True, False), "standard", False, 1),
    ((1, 1, 1), True, "minmax", True, 2),
    ((3, 2, 1), False, "standard", True, 1),
    ((1, 4, 3), (False, True), "minmax", False, 3),
]


def _lstm_surrogate(tiny_ds, lags, delta, norm, randomise, dec_layers):  # type: ignore[no-untyped-def]
    cfg = SurrogateConfig("lstm", lags=lags, seed=4, predict_delta=delta, normalization=norm,
                          **{**TINY, "dec_layers": dec_layers, "enc_layers": 2})
    s = Surrogate(cfg).fit(tiny_ds, TrainConfig(epochs=1, batch_size=64, progress=False))
    return _randomised(s, 9) if randomise else s  # saturating gates and tanh: far from linear


@pytest.mark.parametrize("lags, delta, norm, randomise, dec_layers", _LSTM_CASES)
def test_numpy_lstm_G_equals_torch_jacrev_and_finite_differences(  # type: ignore[no-untyped-def]
        tiny_ds, lags, delta, norm, randomise, dec_layers) -> None:
    from surrogates.linearize import prediction_matrix as torch_G

    s = _lstm_surrogate(tiny_ds, lags, delta, norm, randomise, dec_layers)
    pred = SurrogatePredictor(s)
    assert pred.derivatives == "numpy"
    args = pred._args(*history(tiny_ds, 1, 7, lags, N))
    ref = torch_G(pred._module, *args, mode="rev")  # float64 torch.func jacrev of the rollout
    scale = np.abs(ref.G).max()
    assert scale > 0
    lin = pred.linearize(*args)
    assert isinstance(lin, Prediction) and lin.G.shape == (N * 2, N * 2) and lin.G.dtype == np.float64
    np.testing.assert_allclose(lin.G, ref.G, rtol=0, atol=1e-12 * scale)
    y = pred.rollout(*args)
    np.testing.assert_allclose(y, ref.y_bar, rtol=1e-12, atol=1e-10)
    # exact at Ū
    np.testing.assert_allclose((lin.G @ args[3].ravel()).reshape(N, -1) + lin.psi, y, rtol=1e-12, atol=1e-9)
    # the upper block triangle (an output before an input) is exactly zero
    G4 = lin.G.reshape(N, 2, N, 2)
    assert all(np.all(G4[k, :, s_] == 0.0) for k in range(N) for s_ in range(k + 1, N))
    # every junction state between the forward and the reverse part, with and without the
    # per-step Φ_c block (phi_rows 0: every step; 3: steps of 3 rows or more; never), gives the same G
    ca = pred._args(*args, centered=True)
    for m in range(N + 1):
        for phi_rows in (0, 3, 10**9):
            np.testing.assert_allclose(pred._g_lstm(*ca, split=m, phi_rows=phi_rows)[1], ref.G, rtol=0,
                                       atol=1e-12 * scale, err_msg=f"split {m}, phi_rows {phi_rows}")
    # the earlier torch path is still there
    slow = SurrogatePredictor(s, derivatives="torch").linearize(*args)
    np.testing.assert_allclose(slow.G, ref.G, rtol=0, atol=1e-12 * scale)
    # central differences of the numpy rollout
    np.testing.assert_allclose(lin.G, _fd_jacobian(pred, args), rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize("lags, delta, norm, randomise, dec_layers", _LSTM_CASES)
def test_numpy_lstm_rollout_vjp_equals_torch_and_G_transpose(tiny_ds, lags, delta, norm, randomise, dec_layers) -> None:  # type: ignore[no-untyped-def]
    s = _lstm_surrogate(tiny_ds, lags, delta, norm, randomise, dec_layers)
    fast, slow = SurrogatePredictor(s), SurrogatePredictor(s, derivatives="torch")
    for horizon in (1, N):
        args = history(tiny_ds, 1, 7, lags, horizon)
        gy = np.random.default_rng(horizon).standard_normal((horizon, 2))
        g, ref = fast.rollout_vjp(*args, gy), slow.rollout_vjp(*args, gy)
        assert type(g) is np.ndarray and g.shape == (horizon, 2) and g.dtype == np.float64
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        G = fast.linearize(*args).G
        np.testing.assert_allclose(g.ravel(), G.T @ gy.ravel(), rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("horizon", [1, 2, 9])
def test_numpy_lstm_G_other_horizons_and_float32(fitted, tiny_ds, horizon) -> None:  # type: ignore[no-untyped-def]
    s = fitted["lstm"]
    args = history(tiny_ds, 2, 5, s.config.lags, horizon)
    p64, p32, pt = SurrogatePredictor(s), SurrogatePredictor(s, "float32"), SurrogatePredictor(s, derivatives="torch")
    ref = pt.linearize(*args)
    lin, l32 = p64.linearize(*args), p32.linearize(*args)
    scale = np.abs(ref.G).max()
    np.testing.assert_allclose(lin.G, ref.G, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(lin.psi, ref.psi, rtol=1e-12, atol=1e-9)
    # float32 arithmetic: results in float64, within 1e-4 of the largest entry (float32 rounding
    # through the recurrence; about 1e-6 measured on these networks)
    assert l32.G.dtype == np.float64 and l32.psi.dtype == np.float64
    np.testing.assert_allclose(l32.G, ref.G, rtol=0, atol=1e-4 * scale)
    y32 = p32.rollout(*args)
    assert y32.dtype == np.float64
    np.testing.assert_allclose(y32, p64.rollout(*args), rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose((l32.G @ args[3].ravel()).reshape(horizon, -1) + l32.psi, y32, rtol=1e-6, atol=1e-3)


def test_numpy_lstm_forward_pass_reuse_and_network_check(fitted, tiny_ds) -> None:  # type: ignore[no-untyped-def]
    s = fitted["lstm"]
    args = _point(tiny_ds, s.config.lags)
    yp, up, dp, u, d = (a.copy() for a in args)
    ref = SurrogatePredictor(s).linearize(*args)
    pred = SurrogatePredictor(s)
    y = pred.rollout(yp, up, dp, u, d)
    y += 50.0  # the caller's copy: the kept pass is not touched
    lin = pred.linearize(yp, up, dp, u, d)
    np.testing.assert_array_equal(lin.G, ref.G)
    np.testing.assert_array_equal(lin.psi, ref.psi)
    u[1, 0] += 0.5  # changed in place: a new pass
    np.testing.assert_array_equal(pred.linearize(yp, up, dp, u, d).G,
                                  SurrogatePredictor(s).linearize(yp, up, dp, u, d).G)
    assert not np.array_equal(pred.rollout(*args), pred.rollout(yp, up, dp, u, d))
    bad = Surrogate(s.config).fit(tiny_ds, TrainConfig(epochs=1, batch_size=64, progress=False))
    bad.module_.net.decoder[1] = torch.nn.ReLU()
    with pytest.raises(SurrogateError, match=r"expected a Linear/Tanh chain for the lstm decoder, received .*'ReLU'"):
        SurrogatePredictor(bad)


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
@pytest.mark.parametrize("lags, delta, norm, randomise", _DERIV_CASES)
def test_float32_numpy_paths_within_stated_tolerance_of_float64(tiny_ds, kind, lags, delta, norm, randomise) -> None:  # type: ignore[no-untyped-def]
    """float32 (centered coordinates, weights folded in float64): every block within 5e-5 of its largest entry.

    Measured on these networks (physical units, some with saturating random weights): at most 4e-6
    for A, B, C, e, G, psi and the rollout, 1.2e-5 for the VJP.
    """
    s = _deriv_surrogate(tiny_ds, lags, delta, norm, randomise, kind=kind)
    args = history(tiny_ds, 1, 7, lags, N)
    gy = np.random.default_rng(5).standard_normal((N, 2))
    p64, p32 = SurrogatePredictor(s), SurrogatePredictor(s, "float32")
    l64, l32 = p64.linearize(*args), p32.linearize(*args)
    pairs = {"Y": (p32.rollout(*args), p64.rollout(*args))}
    for a in ("ABCe" if kind == "mlp" else ("G", "psi")):
        pairs[a] = (getattr(l32, a), getattr(l64, a))
    pairs["vjp"] = (p32.rollout_vjp(*args, gy), p64.rollout_vjp(*args, gy))
    for a, (x, ref) in pairs.items():
        assert x.dtype == np.float64 and x.shape == ref.shape
        dev = np.abs(x - ref).max() / np.abs(ref).max()
        assert 0 < dev <= 5e-5, (a, dev)  # float32 arithmetic indeed (not the float64 path), within the bound


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
@pytest.mark.parametrize("lags, delta, norm, randomise", _DERIV_CASES[:2])
def test_float32_jacobian_is_exact_in_value_and_close_in_derivatives(tiny_ds, kind, lags, delta, norm,
                                                                     randomise) -> None:  # type: ignore[no-untyped-def]
    """``jacobian_dtype="float32"`` on a float64 predictor: the linear model reproduces the float64 rollout at
    the point (to float64 rounding), its derivatives are float32-accurate, the rollout and VJP are float64's."""
    s = _deriv_surrogate(tiny_ds, lags, delta, norm, randomise, kind=kind)
    args = history(tiny_ds, 1, 7, lags, N)
    gy = np.random.default_rng(5).standard_normal((N, 2))
    p64, mix = SurrogatePredictor(s), SurrogatePredictor(s, jacobian_dtype="float32")
    assert "jacobian_dtype='float32'" in repr(mix)
    y = p64.rollout(*args)
    np.testing.assert_array_equal(mix.rollout(*args), y)
    np.testing.assert_array_equal(mix.rollout_vjp(*args, gy), p64.rollout_vjp(*args, gy))
    l64, lmix = p64.linearize(*args), mix.linearize(*args)
    if kind == "mlp":
        # value: the LTV-ARX model driven by the point's inputs gives the rollout back
        y_lin = lmix.simulate(args[0], args[1], args[2], args[3], args[4])
        np.testing.assert_allclose(y_lin, y, rtol=1e-12, atol=1e-10 * np.abs(y).max())
        blocks = "ABC"
    else:
        np.testing.assert_allclose(lmix.psi.ravel() + lmix.G @ args[3].ravel(), y.ravel(), rtol=1e-12,
                                   atol=1e-10 * np.abs(y).max())
        blocks = "G"
    for a in blocks:
        x, ref = getattr(lmix, a), getattr(l64, a)
        dev = np.abs(x - ref).max() / np.abs(ref).max()
        assert 0 < dev <= 5e-5, (a, dev)  # float32 arithmetic indeed, within the bound of the float32 paths
    with pytest.raises(SurrogateError, match="jacobian_dtype: expected 'float64', 'float32' or None, received 'half'"):
        SurrogatePredictor(s, jacobian_dtype="half")
