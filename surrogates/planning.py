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
from surrogates.models import LSTMNet, PhysicalModel
from surrogates.surrogate import Surrogate, _arr

__all__ = ["SurrogatePredictor"]

_DTYPES = {"float64": (np.float64, torch.float64), "float32": (np.float32, torch.float32)}


class SurrogatePredictor:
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
    derivatives : {"numpy", "torch"}
        ``"numpy"`` (default): :meth:`linearize` (linear, MLP: the LTV-ARX model; LSTM: ``G``) and
        :meth:`rollout_vjp` analytically in numpy; several times faster. ``"torch"``: :func:`surrogates.linearize.ltv_arx` (``vmap(jacrev)``),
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
                 derivatives: str = "numpy") -> None:
        if not isinstance(surrogate, Surrogate):
            raise SurrogateError(f"surrogate: expected a fitted surrogates.Surrogate, received {type(surrogate).__name__}")
        if dtype not in _DTYPES:
            raise SurrogateError(f"dtype: expected 'float64' or 'float32', received {dtype!r}")
        if lstm_mode not in ("auto", "rev", "fwd"):
            raise SurrogateError(f"lstm_mode: expected 'auto', 'rev' or 'fwd', received {lstm_mode!r}")
        if derivatives not in ("numpy", "torch"):
            raise SurrogateError(f"derivatives: expected 'numpy' or 'torch', received {derivatives!r}")
        surrogate._check_fitted()
        self.surrogate = surrogate
        self.dtype = dtype
        self.lstm_mode = lstm_mode
        self.derivatives = derivatives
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
        self._last_forward: tuple[tuple[int, bytes], tuple[NDArray[Any], NDArray[Any], list[NDArray[Any]]]] | None = None
        self._skeleton: Any = None
        m64 = s._module_as("float64")
        self._offsets = tuple(getattr(m64, k).numpy().copy() for k in ("y_offset", "u_offset", "d_offset"))
        if self.kind == "lstm":
            self._lstm = _LSTMLayers(m64, self._np_dtype)
        else:
            _check_tanh_chain(self._module)
            with torch.no_grad():
                layers, mask = _fused_layers(self._module)            # the torch paths, in dtype
            folded = _centered_layers(m64)                           # the numpy paths: folded in float64
            p, q, r = self.lags
            yo, uo, do = self._offsets
            self._off_z = np.concatenate((np.tile(yo, p), np.tile(uo, q), np.tile(do, r)))
            cast = lambda a: np.ascontiguousarray(a, dtype=self._np_dtype)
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
            self._rest = [(cast(W), cast(b)) for W, b in folded[1:]]
            self._rest_T = [np.ascontiguousarray(W.T) for W, _ in self._rest]  # for the VJP
            self._diag = (np.arange(ny), np.arange(ky - ny, ky))  # J entries of the identity term m * y[t]
            self._mask = mask.numpy().astype(self._np_dtype)
            self._torch_layers = layers
            self._torch_mask = mask

    def _current(self) -> None:
        if self.surrogate.__dict__.get("module_") is not self._source:
            self._refresh()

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
        return f"SurrogatePredictor(kind={self.kind!r}, sizes={self.sizes}, lags={self.lags}, dtype={self.dtype!r}, form={self.form!r})"

    # -------------------------------------------------------------------------- validation
    def _hist(self, name: str, v: ArrayLike | None, width: int, rows: int, off: NDArray[np.float64] | None = None) -> NDArray[Any]:
        """The last ``rows`` rows of a history, validated (fast path for float64 arrays), minus ``off``."""
        if v is None:
            if rows == 0:
                return np.zeros((0, width), self._np_dtype)
            raise SurrogateError(f"{name}: expected an array of at least {rows} rows of history for lags, received None")
        if not (type(v) is np.ndarray and v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == width
                and v.shape[0] >= rows and math.isfinite(v.sum())):
            v = _arr(name, v, 2, width, min_rows=rows)
        out = v[v.shape[0] - rows:]
        if off is not None:
            out = out - off
        return out if self._np_dtype is np.float64 else out.astype(self._np_dtype)

    def _future(self, name: str, v: ArrayLike, width: int, rows: int | None, off: NDArray[np.float64] | None = None) -> NDArray[Any]:
        if not (type(v) is np.ndarray and v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == width
                and (rows is None or v.shape[0] == rows) and math.isfinite(v.sum())):
            v = _arr(name, v, 2, width, rows=rows)
        if v.shape[0] < 1:
            raise SurrogateError(f"{name}: expected at least one step (N >= 1), received 0 rows")
        if off is not None:
            v = v - off
        return v if self._np_dtype is np.float64 else v.astype(self._np_dtype)

    def _args(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
              d: ArrayLike | None, centered: bool = False) -> tuple[NDArray[Any], ...]:
        """Validated ``(y_past, u_past, d_past, u, d)`` in the compute dtype.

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
        """Outputs ``y[1..N]`` ``(N, ny)`` of the surrogate driven by ``u`` and ``d`` (physical units)."""
        args = self._args(y_past, u_past, d_past, u, d, centered=True)
        if self.kind == "lstm":
            return self._forward_lstm(*args)[0].astype(np.float64) + self._offsets[0]
        return self._forward_arx(*args)[0][self.lags[0]:].astype(np.float64) + self._offsets[0]

    def _windows(self, up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any], d: NDArray[Any]) -> NDArray[Any]:
        """``(N, q nu + r nd)`` chronological input and disturbance windows of every step."""
        q, r = self.lags[1], self.lags[2]
        N = u.shape[0]
        idx = self._window_index.get(N)
        if idx is None:
            idx = self._window_index[N] = (np.arange(N)[:, None] + np.arange(q), np.arange(N)[:, None] + np.arange(r))
        us = np.concatenate((up, u)) if q > 1 else u
        ds = np.concatenate((dp, d)) if r > 1 else d
        return np.concatenate((us[idx[0]].reshape(N, -1), ds[idx[1]].reshape(N, -1)), axis=1)

    def _forward_arx(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any],
                     d: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any], list[NDArray[Any]]]:
        """The rollout in centered coordinates (:meth:`_args`), keeping what the derivatives need.

        Returns ``Y (p + N, ny)`` (``y[-p+1..N]``: the history then the rollout), the input and
        disturbance windows ``X (N, q nu + r nd)`` and the tanh activations ``H[l] (N, width)``
        of every step, ``H[l]`` being the input of layer ``l + 1`` (``self._rest[l]``). With
        ``x~ = x - o_x``: ``y~[t+1] = m y~[t] + W_L' h + s_y b_L`` and ``W_1' z~ + b_1`` in the first layer.

        The last pass is kept (read-only for its users) and returned again for the same inputs
        (byte for byte): the SQP linearises at the point it has just rolled out (the initial plan,
        then each accepted line-search point), so :meth:`linearize` there costs only the backward pass.
        """
        key = (u.shape[0], b"".join((yp.tobytes(), up.tobytes(), dp.tobytes(), u.tobytes(), d.tobytes())))
        last = self._last_forward
        if last is not None and last[0] == key:
            return last[1]
        p, ny = self.lags[0], self.sizes[0]
        N = u.shape[0]
        X = self._windows(up, dp, u, d)
        pre = X @ self._W1x_T
        pre += self._b1
        W1y, rest, mask = self._W1y, self._rest, self._mask
        Y = np.empty((p + N, ny), self._np_dtype)
        Y[:p] = yp
        H = [np.empty((N, W.shape[1]), self._np_dtype) for W, _ in rest]
        tanh, dot = np.tanh, np.dot
        for t in range(N):
            a = dot(W1y, Y[t:t + p].reshape(-1))
            a += pre[t]
            for (W, b), Hl in zip(rest, H):
                a = dot(W, tanh(a, out=Hl[t]))
                a += b
            a += mask * Y[t + p - 1]
            Y[t + p] = a
        self._last_forward = (key, (Y, X, H))
        return Y, X, H

    def _rollout_arx_torch(self, yp: torch.Tensor, up: torch.Tensor, dp: torch.Tensor, u: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """The same rollout in torch (differentiable in ``u``; ``addmv`` keeps the graph small)."""
        p, q, r = self.lags
        layers, mask = self._torch_layers, self._torch_mask
        W1, b1 = layers[0]
        ky = p * self.sizes[0]
        us = torch.cat([up, u], 0)
        ds = torch.cat([dp, d], 0)
        Uw = us.unfold(0, q, 1).transpose(1, 2).flatten(1)
        Dw = ds.unfold(0, r, 1).transpose(1, 2).flatten(1)
        pre = torch.addmm(b1, torch.cat([Uw, Dw], 1), W1[:, ky:].T).unbind(0)
        Wy = W1[:, :ky]
        rest = layers[1:]
        ys = list(yp)
        for t in range(u.shape[0]):
            yw = ys[-1] if p == 1 else torch.cat(ys[len(ys) - p:])
            a = torch.addmv(pre[t], Wy, yw)
            for W, b in rest:
                a = torch.addmv(b, W, torch.tanh(a))
            ys.append(torch.addcmul(a, mask, ys[-1]))
        return torch.stack(ys[p:])

    # -------------------------------------------------------------------------------- VJP
    def rollout_vjp(self, y_past: ArrayLike, u_past: ArrayLike | None, d_past: ArrayLike | None, u: ArrayLike,
                    d: ArrayLike | None, gy: ArrayLike) -> NDArray[np.float64]:
        r"""Vector-Jacobian product of the rollout: :math:`(\partial\,\mathrm{vec} Y/\partial\,\mathrm{vec} U)^\top g_y`.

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

    def _ltv_arx(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any], d: NDArray[Any]) -> Any:
        """LTV-ARX model along the rollout, as :func:`surrogates.linearize.ltv_arx` but analytic in numpy."""
        from qpmpc import ARXModel

        ny, nu, nd = self.sizes
        p, q, r = self.lags
        Y, X, H = self._forward_arx(yp, up, dp, u, d)
        N = u.shape[0]
        rows = N * ny
        rest = self._rest
        if rest:
            # output side first: M[t] = W_L' D_{L-1}[t] ... stays (N, ny, width)
            M = rest[-1][0] * (1.0 - H[-1] * H[-1])[:, None, :]
            for (W, _), Hl in zip(reversed(rest[:-1]), reversed(H[:-1])):
                M = (M.reshape(rows, -1) @ W).reshape(N, ny, -1)
                M *= (1.0 - Hl * Hl)[:, None, :]
            J = (M.reshape(rows, -1) @ self._W1).reshape(N, ny, -1)  # (N, ny, nz)
        else:
            J = np.repeat(self._W1[None], N, 0)
        J[:, self._diag[0], self._diag[1]] += self._mask            # y[t+1] = m * y[t] + f(z[t])
        Yw = Y[self._y_index(N)].reshape(N, p * ny)
        Z = np.concatenate((Yw, X), axis=1)                         # (N, nz), ltv_arx's window layout
        if J.dtype != np.float64:
            J, Z, Y = J.astype(np.float64), Z.astype(np.float64), Y.astype(np.float64)
        Z += self._off_z                                            # physical windows (float64)
        e = (Y[p:] + self._offsets[0]) - np.matmul(J, Z[:, :, None])[:, :, 0]
        ky, ku = p * ny, q * nu
        # window position p-1-i is lag i (A[i] multiplies y[t-i])
        A = np.ascontiguousarray(J[:, :, :ky].reshape(N, ny, p, ny).transpose(0, 2, 1, 3)[:, ::-1])
        B = np.ascontiguousarray(J[:, :, ky:ky + ku].reshape(N, ny, q, nu).transpose(0, 2, 1, 3)[:, ::-1])
        C = np.ascontiguousarray(J[:, :, ky + ku:].reshape(N, ny, r, nd).transpose(0, 2, 1, 3)[:, ::-1])
        return ARXModel(A, B, C, e)

    def _y_index(self, N: int) -> NDArray[np.intp]:
        """``(N, p)`` row indices into ``Y`` of every step's chronological output window."""
        idx = self._y_window_index.get(N)
        if idx is None:
            idx = self._y_window_index[N] = np.arange(N)[:, None] + np.arange(self.lags[0])
        return idx

    def _vjp_arx(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any], d: NDArray[Any],
                 gy: NDArray[Any]) -> NDArray[Any]:
        r"""``G^T g_y`` by one reverse pass through the sequential rollout (numpy; linear and MLP).

        With :math:`\lambda` the cotangent of ``y[-p+1..N]`` (``g_y`` on the rollout), for
        ``t = N-1 .. 0``: :math:`v = J[t]^\top \lambda[t+1]` through the layers, then
        :math:`\lambda[t-i] \mathrel{+}= A_i[t]^\top \lambda[t+1]` (the ``y`` part of ``v``) and the
        ``u`` part goes to :math:`u[t-j]`; the latter for all ``t`` in one product at the end.
        """
        ny, nu = self.sizes[0], self.sizes[1]
        p, q = self.lags[0], self.lags[1]
        N = u.shape[0]
        _, _, H = self._forward_arx(yp, up, dp, u, d)
        S = [1.0 - Hl * Hl for Hl in H]
        rest_T, W1y_T, mask = self._rest_T, self._W1y_T, self._mask
        lam = np.zeros((p + N, ny), self._np_dtype)
        lam[p:] = gy
        V = np.empty((N, self._W1.shape[0]), self._np_dtype)  # cotangents of the first pre-activations
        dot = np.dot
        for t in range(N - 1, -1, -1):
            g = lam[t + p]                                  # complete: every later step is done
            v = g
            for k in range(len(rest_T) - 1, -1, -1):
                v = dot(rest_T[k], v)
                v *= S[k][t]
            V[t] = v
            lam[t + p - 1] += mask * g
            lam[t:t + p] += dot(W1y_T, V[t]).reshape(p, ny)
        Gw = (V @ self._W1u).reshape(N, q, nu)              # cotangents of the input windows
        gu = np.zeros((N + q - 1, nu), self._np_dtype)      # u[-q+1 .. N-1]
        for j in range(q):
            gu[j:j + N] += Gw[:, j]
        return gu[q - 1:]

    # ------------------------------------------------------------------------- LSTM (numpy)
    def _forward_lstm(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any],
                      d: NDArray[Any]) -> tuple[NDArray[Any], ...]:
        r"""The LSTM rollout in numpy (centered coordinates, see :meth:`_args`), keeping what ``G`` needs.

        Returns ``Y (N, ny)`` (centered, ``y - o_y``), the states ``Hs, Cs (N + 1, hs)`` (``h[0], c[0]`` from the encoder),
        the gate activations ``S (N, 4 hs)`` (:math:`\sigma(i), \sigma(f), \tanh(g), \sigma(o)` of
        every step, :math:`\sigma(x) = (1 + \tanh(x/2))/2`), ``Tc (N, hs)`` = :math:`\tanh c[k+1]`
        and the decoder's tanh activations ``A[l] (N, width)``. The cell runs step by step, the
        input part of the gates and the decoder batched over the horizon. Kept and reused for
        byte-identical inputs, as :meth:`_forward_arx`.
        """
        key = (u.shape[0], b"".join((yp.tobytes(), up.tobytes(), dp.tobytes(), u.tobytes(), d.tobytes())))
        last = self._last_forward
        if last is not None and last[0] == key:
            return last[1]  # type: ignore[return-value]
        L = self._lstm
        hs, dt = L.hs, self._np_dtype
        a = np.concatenate((yp.ravel(), up.ravel(), dp.ravel()))
        for i, (W, b) in enumerate(L.enc):
            a = np.dot(W, np.tanh(a) if i else a)
            a += b
        hc = np.tanh(a)
        N = u.shape[0]
        Hs = np.empty((N + 1, hs), dt)
        Cs = np.empty((N + 1, hs), dt)
        Hs[0], Cs[0] = hc[:hs], hc[hs:]
        X = np.concatenate((u, d), axis=1) @ L.WxT
        X += L.bx
        S = np.empty((N, 4 * hs), dt)
        Tc = np.empty((N, hs), dt)
        Wh, gsc, gof = L.Wh, L.gate_scale, L.gate_offset
        dot, tanh, mul = np.dot, np.tanh, np.multiply
        for k in range(N):
            g = dot(Wh, Hs[k])
            g += X[k]
            g *= gsc
            s = tanh(g, out=S[k])
            s *= gsc
            s += gof                                        # sigma(i), sigma(f), tanh(g), sigma(o)
            c = mul(s[hs:2 * hs], Cs[k], out=Cs[k + 1])
            c += s[:hs] * s[2 * hs:3 * hs]
            mul(s[3 * hs:], tanh(c, out=Tc[k]), out=Hs[k + 1])
        A = []
        a = Hs[1:]
        for i, (WT, (_, b)) in enumerate(zip(L.decT, L.dec)):
            if i:
                a = tanh(a)
                A.append(a)
            a = a @ WT
            a += b
        Y = a
        if L.delta.any():  # y[k+1] = y[k] + dec(h[k+1]) for the increments
            Y = np.where(L.delta, np.cumsum(np.concatenate((yp[-1:], a)), axis=0)[1:], a)
        out = (Y, Hs, Cs, S, Tc, A)
        self._last_forward = (key, out)  # type: ignore[assignment]
        return out

    def _g_lstm(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any],
                d: NDArray[Any], split: int | None = None, phi_rows: int | None = None) -> tuple[NDArray[Any], NDArray[Any]]:
        r"""``Ȳ`` (centered) and ``G = ∂ vec Y / ∂ vec U`` ``(N ny, N nu)`` of the LSTM, in numpy.

        With ``dec_k = dec(h[k+1])`` (centered units, ``y~[k+1] = m y~[k] + dec_k``),
        :math:`G[k, s] = \partial y[k+1]/\partial u[s] = \sum_{s \le j \le k} m^{[j<k]} \partial dec_j/\partial u[s]`
        (lower block triangular; the encoder does not see ``U``). Per step
        :math:`\dot c' = \sigma_f \dot c + a_i \dot g_i + a_f \dot g_f + a_g \dot g_g`,
        :math:`\dot h' = b \dot c' + a_o \dot g_o`, :math:`\dot g = W_h \dot h + W_x' \dot u`
        (:math:`a_i = \tanh g\,\sigma_i (1-\sigma_i)`, :math:`a_f = c\,\sigma_f(1-\sigma_f)`,
        :math:`a_g = \sigma_i (1 - \tanh^2 g)`, :math:`a_o = \tanh c'\,\sigma_o(1-\sigma_o)`,
        :math:`b = \sigma_o (1 - \tanh^2 c')`), and the decoder Jacobians
        :math:`D_k = \partial dec_k / \partial h[k+1]` come from one reverse pass batched over ``k``.

        Inputs before the junction state ``m`` (:func:`_lstm_split`) are carried forward as
        tangents (``k nu`` of them through step ``k``), the outputs from ``m`` on are carried back
        as cotangent rows (``D_k``, joining at state ``k+1``, growing the batch as the pass goes
        back) to state ``m``, where the two meet in one product; no zero block is propagated.
        A step that carries at least ``phi_rows`` (default ``_PHI_ROWS``) rows forms the step's
        ``(hs, hs)`` block :math:`\Phi_c = \sum_{x=i,f,g} W_{h,x}^\top \operatorname{diag}(a_x)` once, so that
        a row costs one ``hs x 2 hs`` product instead of ``hs x 4 hs``:
        :math:`\dot c' = \dot h \Phi_c + \sigma_f \dot c`, :math:`\dot h' = b \dot c' + a_o (\dot h W_{h,o}^\top)`
        (rows as row vectors, one product with ``[Φ_c | W_h,o^T]``), and in reverse :math:`\bar h = \bar c_{tot} \Phi_c^\top + \bar h' (W_{h,o}^\top \operatorname{diag}(a_o))^\top`.
        ``split`` overrides ``m`` (``0 <= m <= N``); ``split`` and ``phi_rows`` change the cost, not ``G``.
        """
        Y, _, Cs, S, Tc, A = self._forward_lstm(yp, up, dp, u, d)
        L = self._lstm
        hs, dt = L.hs, self._np_dtype
        N, nu = u.shape
        ny = self.sizes[0]
        dec = L.dec
        if len(dec) > 1:  # D[k] = W_L' diag(1 - a_{L-1}^2) ... W_1
            M = dec[-1][0][None] * (1.0 - A[-1] * A[-1])[:, None, :]
            for (W, _), Al in zip(reversed(dec[1:-1]), reversed(A[:-1])):
                M = (M.reshape(N * ny, -1) @ W).reshape(N, ny, -1)
                M *= (1.0 - Al * Al)[:, None, :]
            D = (M.reshape(N * ny, -1) @ dec[0][0]).reshape(N, ny, hs)
        else:
            D = np.broadcast_to(dec[0][0], (N, ny, hs))
        coef, bc, sf = _lstm_coefficients(S, Cs, Tc)
        Gout = np.zeros((N, ny, N * nu), dt)                         # d dec_k / d u[s]
        m = _lstm_split(N, nu, ny, hs) if split is None else split
        WhT, Wxu3 = L.WhT, L.Wxu.reshape(nu, 4, hs)
        phi_rows = _PHI_ROWS if phi_rows is None else phi_rows
        Phi = np.empty((hs, 2 * hs), dt)
        Phi[:, hs:] = L.WhT3[3]

        def phi(k: int, reverse: int) -> NDArray[Any]:
            """``[Φ_c | W_h,o^T]`` of step ``k`` (forward) or ``[Φ_c | W_h,o^T diag(a_o)]`` (reverse), ``(hs, 2 hs)``."""
            np.einsum("gab,gb->ab", L.WhT3[:3], coef[k, :3], out=Phi[:, :hs])
            if reverse:
                np.multiply(L.WhT3[3], coef[k, 3], out=Phi[:, hs:])
            return Phi
        if m:  # forward: tangent rows s*nu + j of u_j[s], s < m
            dH = np.zeros((m * nu, hs), dt)
            dC = np.zeros((m * nu, hs), dt)
            for k in range(m):
                a = k * nu
                if a >= phi_rows:
                    P = dH[:a] @ phi(k, 0)                             # (a, 2 hs): c part, o gate
                    P[:, hs:] *= coef[k, 3]
                    t = dC[:a]
                    t *= sf[k]
                    t += P[:, :hs]
                    np.multiply(t, bc[k], out=dH[:a])
                    dH[:a] += P[:, hs:]
                elif a:
                    Gg = (dH[:a] @ WhT).reshape(a, 4, hs)
                    Gg *= coef[k]
                    c = dC[:a]
                    c *= sf[k]
                    c += Gg[:, 0]
                    c += Gg[:, 1]
                    c += Gg[:, 2]
                    h = np.multiply(c, bc[k], out=dH[:a])
                    h += Gg[:, 3]
                n3 = Wxu3 * coef[k]
                c = np.add(n3[:, 0], n3[:, 1], out=dC[a:a + nu])
                c += n3[:, 2]
                h = np.multiply(c, bc[k], out=dH[a:a + nu])
                h += n3[:, 3]
                Gout[k, :, :a + nu] = D[k] @ dH[:a + nu].T
        if m < N:  # reverse: cotangent rows of dec_k, k = N-1, N-2, ... (block N-1-k)
            R = (N - m) * ny
            LcLh = np.zeros((R, 2 * hs), dt)
            Lc, Lh = LcLh[:, :hs], LcLh[:, hs:]
            Lg = np.empty((R, 4, hs), dt)
            WxuT, Wh = np.ascontiguousarray(L.Wxu.T), L.Wh
            for j in range(N, m, -1):                                 # state j, step j-1
                a = (N - j + 1) * ny
                Lh[a - ny:a] = D[j - 1]
                c = Lc[:a]
                c += Lh[:a] * bc[j - 1]
                np.multiply(c[:, None, :], coef[j - 1, :3], out=Lg[:a, :3])
                np.multiply(Lh[:a], coef[j - 1, 3], out=Lg[:a, 3])
                g = Lg[:a].reshape(a, 4 * hs)
                Gout[N - 1:j - 2 if j > 1 else None:-1, :, (j - 1) * nu:j * nu] = (g @ WxuT).reshape(N - j + 1, ny, nu)
                if j > 1:
                    if a >= phi_rows:
                        Lh[:a] = LcLh[:a] @ phi(j - 1, 1).T
                    else:
                        Lh[:a] = g @ Wh
                    c *= sf[j - 1]
            if m:  # junction: outputs k >= m, inputs s < m
                Xm = Lh @ dH.T
                Xm += Lc @ dC.T
                Gout[m:, :, :m * nu] = Xm.reshape(N - m, ny, m * nu)[::-1]
        G = np.where(L.delta[None, :, None], np.cumsum(Gout, axis=0), Gout) if L.delta.any() else Gout
        return Y, G.reshape(N * ny, N * nu)

    def _vjp_lstm(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any], d: NDArray[Any],
                  gy: NDArray[Any]) -> NDArray[Any]:
        r"""``G^T g_y`` of the LSTM by one reverse pass (numpy).

        The cotangent of ``dec_k`` is :math:`\bar g_k = g_y[k] + m \bar g_{k+1}` (``y~[k+1] = m y~[k] + dec_k``),
        through the decoder batched over ``k`` onto ``h[k+1]``; then back through the cell, one row:
        :math:`\bar c_{tot} = \bar c + b \bar h`, gate cotangents
        :math:`(a_i \bar c_{tot}, a_f \bar c_{tot}, a_g \bar c_{tot}, a_o \bar h)`,
        ``u[k]`` gets :math:`W_{x,u}'^\top \bar g`, :math:`\bar h \leftarrow W_h^\top \bar g + \bar h_{dec}[k-1]`,
        :math:`\bar c \leftarrow \sigma_f \bar c_{tot}`.
        """
        _, _, Cs, S, Tc, A = self._forward_lstm(yp, up, dp, u, d)
        L = self._lstm
        N, nu = u.shape
        g = gy.astype(self._np_dtype, copy=True)
        if L.delta.any():
            g[:, L.delta] = np.cumsum(g[::-1, L.delta], axis=0)[::-1]
        lam = g
        for (W, _), Al in zip(reversed(L.dec), [None, *reversed(A)]):
            if Al is not None:
                lam = lam * (1.0 - Al * Al)
            lam = lam @ W                                           # (N, width) -> (N, hs) at the end
        coef, bc, sf = _lstm_coefficients(S, Cs, Tc)
        hs = L.hs
        Wh, Wxu = L.Wh, L.Wxu
        lg = np.empty((4, hs), self._np_dtype)
        gu = np.empty((N, nu), self._np_dtype)
        h = lam[N - 1].copy()
        c = np.zeros(hs, self._np_dtype)
        for k in range(N - 1, -1, -1):                              # step k: state k -> k+1
            c += h * bc[k]
            np.multiply(c, coef[k, :3], out=lg[:3])
            np.multiply(h, coef[k, 3], out=lg[3])
            v = lg.reshape(-1)
            gu[k] = Wxu @ v
            if k:
                h = v @ Wh
                h += lam[k - 1]
                c *= sf[k]
        return gu

    # ---------------------------------------------------------------------- qpmpc problem
    def arx_skeleton(self) -> Any:
        """An LTI ``qpmpc.ARXModel`` with the surrogate's sizes and lags, to build the ``MPCProblem`` with.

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
                at = lambda off, rows: np.repeat(np.asarray(off, np.float64)[None], rows, 0)
                lin = ltv_arx(self.surrogate._module64(), at(n.y_offset, p), at(n.u_offset, q - 1),
                              at(n.d_offset, r - 1), at(n.u_offset, 1), at(n.d_offset, 1)).model
                m = ARXModel(lin.A[0], lin.B[0], lin.C[0], lin.e[0])  # type: ignore[union-attr]
            else:
                m = ARXModel(np.zeros((p, ny, ny)), np.zeros((q, ny, nu)), np.zeros((r, ny, nd)))
            self._skeleton = _readonly(m)
        return self._skeleton

    def make_problem(self, horizon: int, **kwargs: Any) -> Any:
        """A ``qpmpc.MPCProblem`` on :meth:`arx_skeleton` with ``dense_coefficients=True``.

        ``kwargs`` are those of ``qpmpc.MPCProblem`` (weights, bounds, ``soft_outputs`` ...).
        """
        from qpmpc import MPCProblem

        if "model" in kwargs:
            raise SurrogateError("model: expected no model argument (the predictor supplies arx_skeleton()), received one")
        dense = kwargs.pop("dense_coefficients", True)
        if dense is not True:
            raise SurrogateError(f"dense_coefficients: expected True (every linearisation must fit the QP pattern), received {dense!r}")
        return MPCProblem(self.arx_skeleton(), horizon, dense_coefficients=True, **kwargs)

    def step_shapes(self) -> dict[str, tuple[int, int]]:
        """Shapes of the ``qpmpc.StepData`` histories for this surrogate: ``y_past``, ``u_past``, ``d_past``."""
        ny, nu, nd = self.sizes
        p, q, r = self.lags
        return {"y_past": (p, ny), "u_past": (max(q - 1, 1), nu), "d_past": (r - 1, nd)}


def _centered_layers(model: PhysicalModel) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    r"""Float64 layers ``[(W, b), ...]`` of an ARX network for centered coordinates ``x - o_x``.

    First layer :math:`W_1 \operatorname{diag}(1/s_z)`, :math:`b_1`; last layer
    :math:`\operatorname{diag}(s_y) W_L`, :math:`s_y b_L` (both for a single linear layer):
    ``y~[t+1] = m y~[t] + f~(z~)`` with ``y~ = y - o_y``, ``z~ = z - o_z``.
    """
    net = model.net
    p, q, r = net.p, net.q, net.r
    f64 = lambda t: t.detach().to(torch.float64).numpy().copy()
    sc_z = np.concatenate((np.tile(f64(model.y_scale), p), np.tile(f64(model.u_scale), q), np.tile(f64(model.d_scale), r)))
    layers = [(f64(m.weight), f64(m.bias)) for m in net.net.modules() if isinstance(m, torch.nn.Linear)]
    W, b = layers[0]
    layers[0] = (W / sc_z, b)
    W, b = layers[-1]
    ys = f64(model.y_scale)
    layers[-1] = (ys[:, None] * W, ys * b)
    return layers


def _check_tanh_chain(model: PhysicalModel) -> None:
    """The numpy paths (and :func:`surrogates.linearize._fused_layers`) assume ``Linear (Tanh Linear)*``."""
    net = getattr(model.net, "net", None)
    mods = list(net) if isinstance(net, torch.nn.Sequential) else [net]
    ok = bool(mods) and len(mods) % 2 == 1 and all(
        isinstance(m, torch.nn.Linear if i % 2 == 0 else torch.nn.Tanh) for i, m in enumerate(mods))
    if not ok:
        names = [type(m).__name__ for m in mods]
        raise SurrogateError(f"surrogate: expected a Linear/Tanh chain for a linear or mlp network, received {names}")


def _readonly(model: Any) -> Any:
    for name in ("A", "B", "C", "e"):
        getattr(model, name).flags.writeable = False
    return model


# ------------------------------------------------------------------------------ LSTM (numpy)
class _LSTMLayers:
    r"""The LSTM network's weights in numpy with the normalisation scales folded in.

    For centered coordinates ``x~ = x - o_x`` (:meth:`SurrogatePredictor._args`): encoder ``enc``
    (first layer scaled by ``1/s`` of the past window), cell ``W_x' = W_x \operatorname{diag}(1/s_{ud})``,
    ``b_x``, ``W_h``, decoder ``dec`` with the last layer ``diag(s_y) W_L``, ``s_y b_L``: the output is
    ``y~[k+1] = m y~[k] + dec(h[k+1])``. Folded in float64, then cast to ``dtype``.
    """

    def __init__(self, model: PhysicalModel, dtype: Any) -> None:
        net = model.net
        if not isinstance(net, LSTMNet):
            raise SurrogateError("model: expected an lstm surrogate")
        f64 = lambda t: t.detach().to(torch.float64).numpy().copy()
        ys, us, ds = (f64(getattr(model, k)) for k in ("y_scale", "u_scale", "d_scale"))
        p, q, r = net.p, net.q, net.r
        enc = _linear_tanh_chain(net.encoder, "encoder")
        W, b = enc[0]
        enc[0] = (W / np.concatenate((np.tile(ys, p), np.tile(us, q - 1), np.tile(ds, r - 1))), b)
        Wx = f64(net.cell_x.weight) / np.concatenate((us, ds))
        bx = f64(net.cell_x.bias)
        dec = _linear_tanh_chain(net.decoder, "decoder")
        mask = f64(net.delta_mask)
        W, b = dec[-1]
        dec[-1] = (ys[:, None] * W, ys * b)
        cast = lambda a: np.ascontiguousarray(a, dtype=dtype)
        nu = net.nu
        self.hs: int = net.hs
        self.enc = [(cast(W), cast(b)) for W, b in enc]
        self.WxT = cast(Wx.T)                       # (nu + nd, 4 hs)
        self.Wxu = cast(Wx[:, :nu].T)               # (nu, 4 hs): d gates / d u[k]
        self.bx = cast(bx)
        self.Wh = cast(f64(net.cell_h.weight))      # (4 hs, hs)
        self.WhT = cast(self.Wh.T)                  # (hs, 4 hs)
        self.WhT3 = cast(self.WhT.reshape(self.hs, 4, self.hs).transpose(1, 0, 2))  # W_h,x^T per gate x
        self.dec = [(cast(W), cast(b)) for W, b in dec]
        self.decT = [cast(W.T) for W, _ in dec]
        self.delta = mask > 0.5                     # outputs predicted as increments
        half, one = np.full(net.hs, 0.5), np.ones(net.hs)
        self.gate_scale = cast(np.concatenate((half, half, one, half)))  # sigma(x) = (1 + tanh(x/2)) / 2
        self.gate_offset = cast(np.concatenate((half, half, 0.0 * one, half)))


def _linear_tanh_chain(seq: torch.nn.Module, name: str) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """``[(W, b), ...]`` (float64) of a ``Linear (Tanh Linear)*`` sequential network."""
    mods = list(seq) if isinstance(seq, torch.nn.Sequential) else [seq]
    ok = bool(mods) and len(mods) % 2 == 1 and all(
        isinstance(m, torch.nn.Linear if i % 2 == 0 else torch.nn.Tanh) for i, m in enumerate(mods))
    if not ok:
        raise SurrogateError(f"surrogate: expected a Linear/Tanh chain for the lstm {name}, "
                             f"received {[type(m).__name__ for m in mods]}")
    return [(m.weight.detach().to(torch.float64).numpy().copy(), m.bias.detach().to(torch.float64).numpy().copy())
            for m in mods[::2]]


def _lstm_coefficients(S: NDArray[Any], Cs: NDArray[Any], Tc: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    """``(a_i, a_f, a_g, a_o)`` ``(N, 4, hs)``, ``b`` and ``σ_f`` ``(N, hs)`` of every step (see ``_g_lstm``)."""
    N, hs = Tc.shape
    S4 = S.reshape(N, 4, hs)
    si, sf, tg, so = S4[:, 0], S4[:, 1], S4[:, 2], S4[:, 3]
    coef = np.empty((N, 4, hs), S.dtype)
    np.multiply(tg * si, 1.0 - si, out=coef[:, 0])
    np.multiply(Cs[:-1] * sf, 1.0 - sf, out=coef[:, 1])
    np.multiply(si, 1.0 - tg * tg, out=coef[:, 2])
    np.multiply(Tc * so, 1.0 - so, out=coef[:, 3])
    return coef, so * (1.0 - Tc * Tc), sf


#: Rows from which a step of the LSTM's ``G`` forms its ``Φ_c`` block (see ``_g_lstm``): at hs = 256 on the benchmark
#: machine forming [Φ_c | Φ_h] took 0.34 ms (float64) / 0.19 ms (float32) and saved 15 / 6 µs per row; 16-24
#: rows were best in a sweep (multizone G 11.4 ms against 13.5 ms without, float64).
_PHI_ROWS = 24


def _lstm_split(N: int, nu: int, ny: int, hs: int) -> int:
    r"""Junction state ``m`` of the LSTM's ``G``: forward tangents before it, reverse cotangents after.

    In units of one ``(4 hs) x hs`` product per row: the forward pass carries ``k nu`` tangents
    through step ``k`` for ``k = 1..m-1``, the reverse pass ``(k + 1 - m) ny`` cotangent rows back
    from output ``k >= m`` to state ``m`` (to state 1 when ``m = 0``), and the junction costs
    ``(N - m) ny`` x ``m nu`` products of length ``2 hs``.
    """
    def cost(m: int) -> float:
        fwd = m * (m - 1) // 2 * nu
        rev = (N - m) * (N - m - 1) // 2 * ny if m == 0 else (N - m) * (N - m + 1) // 2 * ny
        return fwd + rev + (N - m) * ny * m * nu / (2.0 * hs)
    return min(range(N + 1), key=cost)
