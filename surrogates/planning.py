r"""A trained surrogate as a qpmpc prediction model: rollout, linearisation and gradients in numpy.

:class:`SurrogatePredictor` wraps a fitted :class:`~surrogates.Surrogate` so that qpmpc's planners
(:class:`qpmpc.sqp.SQPSolver`, :class:`qpmpc.baselines.GDMSolver`, :class:`qpmpc.baselines.SLSQPSolver`)
can use it through the numpy-only :class:`qpmpc.sqp.Linearizable` protocol; qpmpc itself never
imports torch. With ``Y = F(U)`` the surrogate's rollout over the horizon from the history
``(y_past, u_past, d_past)`` and the forecast ``d``:

* :meth:`~SurrogatePredictor.rollout` is :math:`F(U)`, ``(N, ny)``;
* :meth:`~SurrogatePredictor.linearize` is exact (value and first derivatives) at :math:`\bar U`:
  an LTV-ARX model for linear and MLP surrogates (docs/design.md §4, sparse QP form),

  .. math::

      y[t+1] \approx \sum_{i<p} A_i[t] y[t-i] + \sum_{j<q} B_j[t] u[t-j] + \sum_{k<r} C_k[t] d[t-k] + e[t],

  or, for an LSTM (whose hidden state is no ARX lag), the prediction
  :math:`Y \approx \bar Y + G (U - \bar U)` as a :class:`qpmpc.Prediction` (condensed QP form);
* :meth:`~SurrogatePredictor.rollout_vjp` is :math:`G^\top g_y` for a cotangent ``g_y`` on ``Y``
  (one reverse pass through the rollout), the gradient the GDM and SLSQP baselines need.

The numpy paths work in centered coordinates ``x~ = x - o_x`` (the normalisation offsets, subtracted
in float64 before any cast to float32) on the weights with the normalisation scales folded in (in
float64). The rollout of linear and MLP surrogates is ``W_1' z~ + b_1``, tanh, ..., ``W_L' h + s_y b_L``
plus ``m * y~[t]`` for the outputs predicted as increments (mask ``m``). Their derivatives are analytic and in numpy too
(``derivatives="numpy"``, the default): the linearisation runs the rollout once keeping the tanh
activations ``h_l[t]`` of the ``N`` windows, then one reverse pass batched over the windows,

.. math::

    J[t] = \partial y[t+1] / \partial \bar z[t]
         = W_L' D_{L-1}[t] W_{L-1} \cdots D_1[t] W_1' + [\,0 \;\; \operatorname{diag}(m) \;\; 0\,],
    \qquad D_l[t] = \operatorname{diag}(1 - h_l[t]^2),

(the identity block on ``y[t]``, the newest lag of the window), and ``rollout_vjp`` is one reverse pass
through the sequential rollout.

The LSTM's rollout and ``G`` run in numpy too (scales folded into the encoder input layer, the cell
input weights and the decoder output layer): the cell step by step, its input
part and the decoder batched over the horizon; ``G`` (lower block triangular, the encoder does not
see ``U``) from forward tangents of the first inputs and reverse cotangents of the last outputs that
meet at one state, see :meth:`SurrogatePredictor._g_lstm`; ``rollout_vjp`` is one reverse pass.

The kernels live in :mod:`surrogates.planning_arx` (linear and MLP) and
:mod:`surrogates.planning_lstm`. The hidden layers of an ensemble of ``K`` equal MLPs
(:func:`surrogates.ensemble`, block-diagonal) are kept as their ``K`` blocks
(:class:`surrogates.planning_arx.BlockDiagonal`), so the rollout, the linearisation and the VJP cost
``K`` times one member's, not ``K^2``.

``derivatives="torch"`` keeps the earlier torch paths (:func:`surrogates.linearize.ltv_arx`'s
``vmap(jacrev)``, :func:`surrogates.linearize.prediction_matrix`'s ``jacrev``/``jacfwd`` of the
LSTM rollout, autograd through the rollout) on a frozen copy of the network. Inputs that are already
finite float64 arrays of the right shape skip the conversion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from surrogates.errors import SurrogateError
from surrogates.linearize import _fused_layers, ltv_arx, prediction_matrix
from surrogates.models import PhysicalModel
from surrogates.planning_arx import ARXKernels, BlockDiagonal, _centered_layers, _check_tanh_chain, block_diagonal
from surrogates.planning_lstm import LSTMKernels, _LSTMLayers
from surrogates.surrogate import Surrogate, _arr

__all__ = ["SurrogatePredictor"]

_DTYPES = {"float64": (np.float64, torch.float64), "float32": (np.float32, torch.float32)}


class SurrogatePredictor(ARXKernels, LSTMKernels):
    r"""A fitted surrogate as a :class:`qpmpc.sqp.Linearizable` model (numpy in, numpy out).

    Histories follow :class:`qpmpc.StepData` (chronological, the last row is the latest):
    ``y_past (>= p, ny)``, ``u_past (>= q-1, nu)`` (qpmpc passes ``max(q-1, 1)`` rows; only the
    last ``q-1`` are used), ``d_past (>= r-1, nd)``; ``u (N, nu)``, ``d (N, nd)``. A history that
    needs no rows may be ``None``.

    Parameters
    ----------
    surrogate : Surrogate
        A fitted surrogate (kind ``linear``, ``mlp`` or ``lstm``).
    dtype : {"float64", "float32"}
        Arithmetic of the rollout and the derivatives (results are float64 arrays either way).
        ``float32`` is about twice as fast; its deviation from float64, relative to each block's
        largest entry, is about 1e-6 (see ``benchmarks/RESULTS_surrogates.md``), which a line
        search on small objective differences may notice.
    lstm_mode : {"auto", "rev", "fwd"}
        How ``G`` of an LSTM is computed with ``derivatives="torch"`` (see
        :meth:`surrogates.Surrogate.prediction_matrix`).
    jacobian_dtype : {"float64", "float32"}, optional
        Arithmetic of the derivative passes of :meth:`linearize` (numpy derivatives of MLP and LSTM
        surrogates) when it differs from ``dtype`` (default: ``dtype``). With ``dtype="float64"``
        and ``jacobian_dtype="float32"`` the rollout, ``Ȳ`` and the offsets ``e`` (``ψ``) stay
        float64, so the linearisation is exact in value at the point and its derivatives are
        float32-accurate (about 1e-6 of each block's largest entry); :meth:`rollout_vjp` stays in
        ``dtype``.
    derivatives : {"numpy", "torch"}
        ``"numpy"`` (default): :meth:`linearize` (linear, MLP: the LTV-ARX model; LSTM: ``G``) and
        :meth:`rollout_vjp` analytically in numpy; several times faster. ``"torch"``:
        :func:`surrogates.linearize.ltv_arx` (``vmap(jacrev)``),
        :func:`surrogates.linearize.prediction_matrix` (``jacrev``/``jacfwd`` of the LSTM rollout)
        and autograd through the rollout. Both agree to rounding (about 1e-13 relative). The
        rollout itself always runs in numpy.

    Attributes
    ----------
    kind : str
        ``"linear"``, ``"mlp"`` or ``"lstm"``.
    form : str
        The QP form the linearisation needs: ``"sparse"`` (an ARX model) for linear and MLP
        surrogates, ``"condensed"`` (a :class:`qpmpc.Prediction`) for LSTMs.
    sizes, lags : tuple of int
        ``(ny, nu, nd)`` and ``(p, q, r)``.

    Notes
    -----
    The predictor holds a frozen copy of the surrogate's weights; it takes a new copy by itself
    when the surrogate is fitted or loaded again (a new network), not when the surrogate's
    network is changed in place.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import StepData
    >>> from qpmpc.sqp import SQPSolver
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    >>> rng = np.random.default_rng(0)
    >>> u = rng.uniform(size=(3, 30, 1)); y = np.zeros((3, 31, 1))
    >>> for t in range(30): y[:, t + 1] = 0.9 * y[:, t] + 0.5 * np.tanh(u[:, t])
    >>> ds = TrajectoryDataset(y, u, np.zeros((3, 30, 0)), np.zeros((3, 31)), ("train", "val", "test"),
    ...                        ("T",), ("fan",), ())
    >>> cfg = SurrogateConfig("mlp", lags=(1, 1, 1), hidden=8, layers=1)
    >>> pred = SurrogatePredictor(Surrogate(cfg).fit(ds, TrainConfig(epochs=2, progress=False)))
    >>> pred.form, pred.sizes, pred.output_names
    ('sparse', (1, 1, 0), ('T',))
    >>> pb = pred.make_problem(5, soft_outputs=(0,), c_u=1.0, u_min=0.0, u_max=1.0, y_lo=0.5, y_hi=2.0)
    >>> data = StepData(y_past=[[0.0]], u_past=[[0.0]], d_forecast=np.zeros((5, 0)))
    >>> res = SQPSolver(pb, pred).solve(data)
    >>> res.status.value, res.objective <= res.objectives[0]
    ('solved', True)
    """

    def __init__(self, surrogate: Surrogate, dtype: str = "float64", *, lstm_mode: str = "auto",
                 derivatives: str = "numpy", jacobian_dtype: str | None = None) -> None:
        if not isinstance(surrogate, Surrogate):
            raise SurrogateError("surrogate: expected a fitted surrogates.Surrogate, "
                                 f"received {type(surrogate).__name__}")
        if dtype not in _DTYPES:
            raise SurrogateError(f"dtype: expected 'float64' or 'float32', received {dtype!r}")
        if lstm_mode not in ("auto", "rev", "fwd"):
            raise SurrogateError(f"lstm_mode: expected 'auto', 'rev' or 'fwd', received {lstm_mode!r}")
        if derivatives not in ("numpy", "torch"):
            raise SurrogateError(f"derivatives: expected 'numpy' or 'torch', received {derivatives!r}")
        if jacobian_dtype is not None and jacobian_dtype not in _DTYPES:
            raise SurrogateError(f"jacobian_dtype: expected 'float64', 'float32' or None, received {jacobian_dtype!r}")
        surrogate._check_fitted()
        self.surrogate = surrogate
        self.dtype = dtype
        self.lstm_mode = lstm_mode
        self.derivatives = derivatives
        self.jacobian_dtype = dtype if jacobian_dtype is None else jacobian_dtype
        self._refresh()

    # ------------------------------------------------------------------------------- state
    def _refresh(self) -> None:
        """Take the frozen copy of the network (and its folded numpy layers) from the surrogate."""
        s = self.surrogate
        self._source = s.module_
        self.kind: str = s.config.kind
        self.form: str = "condensed" if self.kind == "lstm" else "sparse"
        self.lags: tuple[int, int, int] = tuple(s.config.lags)  # type: ignore[assignment]
        self.sizes: tuple[int, int, int] = s.sizes
        self.output_names: tuple[str, ...] = tuple(s.output_names_)
        self.input_names: tuple[str, ...] = tuple(s.input_names_)
        self.disturbance_names: tuple[str, ...] = tuple(s.disturbance_names_)
        self._np_dtype, self._torch_dtype = _DTYPES[self.dtype]
        self._module: PhysicalModel = s._module_as(self.dtype)
        self._ltv_cache: dict[int, Any] = {}
        self._window_index: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}
        self._y_window_index: dict[int, NDArray[np.intp]] = {}
        self._last_forward: (
            tuple[tuple[int, bytes], tuple[NDArray[Any], NDArray[Any], list[NDArray[Any]]]] | None) = None
        self._skeleton: Any = None
        m64 = s._module_as("float64")
        self._offsets = tuple(getattr(m64, k).numpy().copy() for k in ("y_offset", "u_offset", "d_offset"))
        self._jac_dtype = _DTYPES[self.jacobian_dtype][0]
        if self.kind == "lstm":
            self._lstm = _LSTMLayers(m64, self._np_dtype)
            self._lstm_jac = self._lstm if self._jac_dtype is self._np_dtype else _LSTMLayers(m64, self._jac_dtype)
        else:
            _check_tanh_chain(self._module)
            with torch.no_grad():
                layers, mask = _fused_layers(self._module)            # the torch paths, in dtype
            folded = _centered_layers(m64)                           # the numpy paths: folded in float64
            p, q, r = self.lags
            yo, uo, do = self._offsets
            self._off_z = np.concatenate((np.tile(yo, p), np.tile(uo, q), np.tile(do, r)))
            def cast(a: ArrayLike) -> NDArray[Any]:
                return np.ascontiguousarray(a, dtype=self._np_dtype)

            p, ny = self.lags[0], self.sizes[0]
            ky = p * ny
            ku = self.lags[1] * self.sizes[1]
            W1, b1 = (cast(t) for t in folded[0])
            self._W1 = W1                                         # (h1, nz), for the Jacobian
            self._W1y = np.ascontiguousarray(W1[:, :ky])          # (h1, p ny)
            self._W1y_T = np.ascontiguousarray(self._W1y.T)       # (p ny, h1), for the VJP
            self._W1u = np.ascontiguousarray(W1[:, ky:ky + ku])   # (h1, q nu), for the VJP
            self._W1x_T = np.ascontiguousarray(W1[:, ky:].T)      # (q nu + r nd, h1)
            self._b1 = b1
            K = _ensemble_members(s)
            # hidden layers of an ensemble of K equal members: block-diagonal (cost K, not K^2)
            self._rest = [(block_diagonal(cast(W), K) if i < len(folded) - 2 else cast(W), cast(b))
                          for i, (W, b) in enumerate(folded[1:])]
            self._rest_T = [W.T if isinstance(W, BlockDiagonal) else np.ascontiguousarray(W.T)
                            for W, _ in self._rest]               # for the VJP
            if self._jac_dtype is self._np_dtype:                 # the Jacobian's layers (jacobian_dtype)
                self._jac_W1, self._jac_rest = self._W1, self._rest
            else:
                jd = self._jac_dtype
                self._jac_W1 = np.ascontiguousarray(folded[0][0], dtype=jd)
                self._jac_rest = [(block_diagonal(np.ascontiguousarray(W, dtype=jd), K) if i < len(folded) - 2
                                   else np.ascontiguousarray(W, dtype=jd), b) for i, (W, b) in enumerate(folded[1:])]
            self._diag = (np.arange(ny), np.arange(ky - ny, ky))  # J entries of the identity term m * y[t]
            self._mask = mask.numpy().astype(self._np_dtype)
            self._torch_layers = layers
            self._torch_mask = mask

    def _current(self) -> None:
        if self.surrogate.__dict__.get("module_") is not self._source:
            self._refresh()

    def forget_last_pass(self) -> None:
        """Drop the kept forward pass (see :meth:`rollout_vjp`), so that the next call computes its own.

        Results do not change; a benchmark that times several planners on the same inputs calls it
        between them, so that a planner does not reuse the pass of the one before it.
        """
        self._last_forward = None

    @property
    def ny(self) -> int:
        return self.sizes[0]

    @property
    def nu(self) -> int:
        return self.sizes[1]

    @property
    def nd(self) -> int:
        return self.sizes[2]

    def __repr__(self) -> str:
        jac = f", jacobian_dtype={self.jacobian_dtype!r}" if self.jacobian_dtype != self.dtype else ""
        return (f"SurrogatePredictor(kind={self.kind!r}, sizes={self.sizes}, lags={self.lags}, "
                f"dtype={self.dtype!r}{jac}, form={self.form!r})")

    # -------------------------------------------------------------------------- validation
    def _hist(self, name: str, v: ArrayLike | None, width: int, rows: int,
              off: NDArray[np.float64] | None = None) -> NDArray[Any]:
        """Return the last ``rows`` rows of a history, validated, minus ``off`` (fast path for float64 arrays)."""
        if v is None:
            if rows == 0:
                return np.zeros((0, width), self._np_dtype)
            raise SurrogateError(f"{name}: expected an array of at least {rows} rows of history for lags, "
                                 "received None")
        if not (type(v) is np.ndarray and v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == width
                and v.shape[0] >= rows and math.isfinite(v.sum())):
            v = _arr(name, v, 2, width, min_rows=rows)
        out = v[v.shape[0] - rows:]
        if off is not None:
            out = out - off
        return out if self._np_dtype is np.float64 else out.astype(self._np_dtype)

    def _future(self, name: str, v: ArrayLike, width: int, rows: int | None,
                off: NDArray[np.float64] | None = None) -> NDArray[Any]:
        if not (type(v) is np.ndarray and v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == width
                and (rows is None or v.shape[0] == rows) and math.isfinite(v.sum())):
            v = _arr(name, v, 2, width, rows=rows)
        if v.shape[0] < 1:
            raise SurrogateError(f"{name}: expected at least one step (N >= 1), received 0 rows")
        if off is not None:
            v = v - off
        return v if self._np_dtype is np.float64 else v.astype(self._np_dtype)

    def _args(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
              d: ArrayLike | None, centered: bool = False,
              ) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
        """Return the validated ``(y_past, u_past, d_past, u, d)`` in the compute dtype.

        ``centered``: minus the normalisation offsets (in float64, before a cast to float32), the
        coordinates of the numpy paths, which keeps float32 rounding relative to the signals'
        spread rather than to their absolute values (e.g. 293 K).
        """
        self._current()
        ny, nu, nd = self.sizes
        p, q, r = self.lags
        yo, uo, do = self._offsets if centered else (None, None, None)
        uu = self._future("u", u, nu, None, uo)
        N = uu.shape[0]
        dd = np.zeros((N, 0), self._np_dtype) if d is None and nd == 0 else self._future("d", d, nd, N, do)  # type: ignore[arg-type]
        return (self._hist("y_past", y_past, ny, p, yo), self._hist("u_past", u_past, nu, q - 1, uo),
                self._hist("d_past", d_past, nd, r - 1, do), uu, dd)

    def _tensor(self, a: NDArray[Any]) -> torch.Tensor:
        return torch.as_tensor(a, dtype=self._torch_dtype)

    # ----------------------------------------------------------------------------- rollout
    def rollout(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
                d: ArrayLike | None) -> NDArray[np.float64]:
        """Return the outputs ``y[1..N]`` ``(N, ny)`` of the surrogate driven by ``u``, ``d`` (physical units)."""
        args = self._args(y_past, u_past, d_past, u, d, centered=True)
        if self.kind == "lstm":
            return self._forward_lstm(*args)[0].astype(np.float64) + self._offsets[0]
        return self._forward_arx(*args)[0][self.lags[0]:].astype(np.float64) + self._offsets[0]

    # -------------------------------------------------------------------------------- VJP
    def rollout_vjp(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
                    d: ArrayLike | None, gy: ArrayLike) -> NDArray[np.float64]:
        r"""Return the vector-Jacobian product of the rollout.

        That is :math:`(\partial\,\mathrm{vec} Y/\partial\,\mathrm{vec} U)^\top g_y`.

        Parameters
        ----------
        gy : array_like
            ``(N, ny)`` cotangent on ``y[1..N]`` (e.g. :math:`\partial J/\partial Y`).

        Returns
        -------
        ndarray
            ``(N, nu)``; one forward and one backward pass, no graph kept afterwards (in numpy, the
            forward pass reused when the last call had the same inputs; with ``derivatives="torch"``:
            torch autograd).
        """
        fast = self.derivatives == "numpy"
        args = self._args(y_past, u_past, d_past, u, d, centered=fast)
        N = args[3].shape[0]
        g = self._future("gy", gy, self.ny, N)
        if fast:
            vjp = self._vjp_lstm if self.kind == "lstm" else self._vjp_arx
            return vjp(*args, g).astype(np.float64, copy=False)
        yp, up, dp, dd = (self._tensor(a) for a in (args[0], args[1], args[2], args[4]))
        ut = torch.tensor(args[3], dtype=self._torch_dtype, requires_grad=True)
        with torch.enable_grad():
            Y = (self._module.rollout(yp, up, dp, ut, dd) if self.kind == "lstm"
                 else self._rollout_arx_torch(yp, up, dp, ut, dd))
            (grad,) = torch.autograd.grad(Y, ut, grad_outputs=self._tensor(g))
        return grad.numpy().astype(np.float64)

    # -------------------------------------------------------------------------- linearize
    def linearize(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
                  d: ArrayLike | None) -> Any:
        r"""Linearisation along the rollout of ``u``: ``qpmpc.ARXModel`` (LTV, horizon ``N``) or ``qpmpc.Prediction``.

        Linear surrogates: their own ARX model (computed once per horizon). MLP: the LTV-ARX model
        of :meth:`surrogates.Surrogate.linearize`, by default analytically in numpy (one rollout
        keeping the activations, then one reverse pass batched over the ``N`` windows; see the module
        notes), with ``derivatives="torch"`` from :func:`surrogates.linearize.ltv_arx`.
        LSTM: :math:`G = \partial\,\mathrm{vec} Y / \partial\,\mathrm{vec} U` ``(N ny, N nu)`` of the
        whole rollout and ``ψ = Ȳ - G Ū``, i.e. :math:`Y \approx \bar Y + G (U - \bar U)`, by
        default in numpy (:meth:`_g_lstm`), with ``derivatives="torch"`` from
        :func:`surrogates.linearize.prediction_matrix`.
        """
        from qpmpc import Prediction

        args = self._args(y_past, u_past, d_past, u, d, centered=self.derivatives == "numpy")
        if self.kind == "linear":
            N = args[3].shape[0]
            m = self._ltv_cache.get(N)
            if m is None:
                m = self._ltv_cache[N] = _readonly(self.arx_skeleton().as_ltv(N))
            return m
        if self.kind == "mlp":
            if self.derivatives == "numpy":
                return self._ltv_arx(*args)
            return ltv_arx(self._module, *args).model
        if self.derivatives == "numpy":
            Y, G = self._g_lstm(*args)
            return Prediction.linearized(G.astype(np.float64, copy=False), Y.astype(np.float64) + self._offsets[0],
                                         args[3].astype(np.float64) + self._offsets[1])
        lin = prediction_matrix(self._module, *args, mode=self.lstm_mode)
        return Prediction.linearized(lin.G, lin.y_bar, lin.u_bar)  # type: ignore[arg-type]

    # ---------------------------------------------------------------------- qpmpc problem
    def arx_skeleton(self) -> Any:
        """Return an LTI ``qpmpc.ARXModel`` with the surrogate's sizes and lags, to build the ``MPCProblem`` with.

        Linear surrogates: their own ARX model (:meth:`surrogates.Surrogate.to_arx`). MLP: the
        one-step linearisation at the training means (a local model; SQP replaces it every
        iteration). LSTM: zero coefficients (sizes and lags only; an LSTM has no ARX form). The
        problem must reserve every coefficient: ``dense_coefficients=True`` (see :meth:`make_problem`).
        """
        self._current()
        if self._skeleton is None:
            from qpmpc import ARXModel

            ny, nu, nd = self.sizes
            p, q, r = self.lags
            if self.kind == "linear":
                m = self.surrogate.to_arx()
            elif self.kind == "mlp":
                n = self.surrogate.normalizer_
                def at(off: ArrayLike, rows: int) -> NDArray[np.float64]:
                    return np.repeat(np.asarray(off, np.float64)[None], rows, 0)

                lin = ltv_arx(self.surrogate._module64(), at(n.y_offset, p), at(n.u_offset, q - 1),
                              at(n.d_offset, r - 1), at(n.u_offset, 1), at(n.d_offset, 1)).model
                if lin is None:  # pragma: no cover - ltv_arx always returns its model
                    raise SurrogateError("surrogate: the LTV-ARX linearisation returned no model")
                m = ARXModel(lin.A[0], lin.B[0], lin.C[0], lin.e[0])
            else:
                m = ARXModel(np.zeros((p, ny, ny)), np.zeros((q, ny, nu)), np.zeros((r, ny, nd)))
            self._skeleton = _readonly(m)
        return self._skeleton

    def make_problem(self, horizon: int, **kwargs: Any) -> Any:
        """Return a ``qpmpc.MPCProblem`` on :meth:`arx_skeleton` with ``dense_coefficients=True``.

        ``kwargs`` are those of ``qpmpc.MPCProblem`` (weights, bounds, ``soft_outputs`` ...).
        """
        from qpmpc import MPCProblem

        if "model" in kwargs:
            raise SurrogateError("model: expected no model argument (the predictor supplies arx_skeleton()), "
                                 "received one")
        dense = kwargs.pop("dense_coefficients", True)
        if dense is not True:
            raise SurrogateError("dense_coefficients: expected True (every linearisation must fit the QP pattern), "
                                 f"received {dense!r}")
        return MPCProblem(self.arx_skeleton(), horizon, dense_coefficients=True, **kwargs)

    def step_shapes(self) -> dict[str, tuple[int, int]]:
        """Shapes of the ``qpmpc.StepData`` histories for this surrogate: ``y_past``, ``u_past``, ``d_past``."""
        ny, nu, nd = self.sizes
        p, q, r = self.lags
        return {"y_past": (p, ny), "u_past": (max(q - 1, 1), nu), "d_past": (r - 1, nd)}


def _readonly(model: Any) -> Any:
    for name in ("A", "B", "C", "e"):
        getattr(model, name).flags.writeable = False
    return model


def _ensemble_members(s: Surrogate) -> int:
    """``K`` for an ensemble of ``K`` MLPs of equal widths (:func:`surrogates.ensemble`), else 1."""
    ens = (getattr(s, "metadata_", None) or {}).get("ensemble") or {}
    widths = list(ens.get("hidden") or [])
    return len(widths) if len(widths) > 1 and len(set(widths)) == 1 else 1

