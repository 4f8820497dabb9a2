r"""The surrogate estimator: fit on a dataset, predict by rollout, linearise for qpmpc, save/load.

A :class:`Surrogate` follows the scikit-learn contract: ``__init__`` only stores the
:class:`~surrogates.SurrogateConfig`; :meth:`Surrogate.fit` validates, learns and returns
``self``; learned attributes end in ``_``; using an unfitted surrogate raises
:class:`~surrogates.NotFittedError`.

History convention (as :class:`qpmpc.StepData`): ``y_past`` ``(>= p, ny)``, ``u_past``
``(>= q-1, nu)``, ``d_past`` ``(>= r-1, nd)``, chronological (the last row is the latest:
``y[0]``, ``u[-1]``, ``d[-1]``; only the last ``p``, ``q-1``, ``r-1`` rows are used); ``u``, ``d``
``(N, nu)``, ``(N, nd)`` the inputs and disturbance forecast over the horizon.
"""

from __future__ import annotations

import copy
import os
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from surrogates.data import TrajectoryDataset
from surrogates.errors import NotFittedError, SurrogateError
from surrogates.linearize import (
    Linearization,
    ltv_arx,
    prediction_matrix,
    prediction_matrix_from_ltv,
)
from surrogates.models import Normalizer, PhysicalModel, SurrogateConfig, build_network
from surrogates.training import (
    History,
    TrainConfig,
    fit_linear_least_squares,
    make_windows,
    resolve_device,
    train,
)

__all__ = ["Surrogate"]


def _arr(
    name: str, v: ArrayLike, ndim: int, width: int, min_rows: int | None = None, rows: int | None = None
) -> NDArray[np.float64]:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SurrogateError(f"{name}: expected a numeric array, received {type(v).__name__} ({exc})") from exc
    if a.ndim == ndim - 1 and width == 0 and a.size == 0:
        a = a.reshape(*a.shape, 0)
    if a.ndim != ndim or a.shape[-1] != width:
        what = "(..., rows, {w})" if ndim == 3 else "(rows, {w})"
        raise SurrogateError(f"{name}: expected shape {what.format(w=width)}, received {a.shape}")
    if min_rows is not None and a.shape[-2] < min_rows:
        raise SurrogateError(f"{name}: expected at least {min_rows} rows of history for lags, received {a.shape[-2]}")
    if rows is not None and a.shape[-2] != rows:
        raise SurrogateError(f"{name}: expected {rows} rows (the horizon), received {a.shape[-2]}")
    if not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise SurrogateError(f"{name}: expected finite values, received {a[bad]} at index {bad}")
    return a


class Surrogate:
    """A Linear / MLP / LSTM surrogate of a building with lags, normalisation and signal names.

    Parameters
    ----------
    config : SurrogateConfig
        Hyperparameters (kind, lags, widths, seed).

    Attributes
    ----------
    module_ : PhysicalModel
        The trained network with its normalisation (float32).
    normalizer_ : Normalizer
        Normalisation fitted on the training trajectories.
    output_names_, input_names_, disturbance_names_ : tuple of str
        Signal order of ``y``, ``u``, ``d``.
    history_ : History
        Training history.
    metadata_ : dict
        Training metadata (dataset metadata, train config, timings, versions).

    Examples
    --------
    >>> import numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    >>> rng = np.random.default_rng(0)
    >>> u = rng.uniform(size=(3, 30, 1)); y = np.zeros((3, 31, 1))
    >>> for t in range(30): y[:, t + 1] = 0.9 * y[:, t] + 0.5 * u[:, t]
    >>> ds = TrajectoryDataset(y, u, np.zeros((3, 30, 0)), np.zeros((3, 31)), ("train", "val", "test"),
    ...                        ("T",), ("fan",), ())
    >>> m = Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(ds, TrainConfig(progress=False))
    >>> pred = m.predict(y[0, :1], u[0, :0], np.zeros((0, 0)), u[0, :3], np.zeros((3, 0)))
    >>> np.round(pred, 6).ravel().tolist() == np.round(y[0, 1:4], 6).ravel().tolist()
    True
    """

    _copies: dict[str, PhysicalModel]  # per-dtype frozen copies of ``module_`` (see ``_module_as``)

    def __init__(self, config: SurrogateConfig | None = None) -> None:
        self.config = config if config is not None else SurrogateConfig()

    # ------------------------------------------------------------------------------- state
    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "module_")

    def _check_fitted(self) -> PhysicalModel:
        if not self.is_fitted:
            raise NotFittedError("this Surrogate is not fitted yet: call fit(dataset) or surrogates.load(path) first")
        return self.module_

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(ny, nu, nd)``."""
        self._check_fitted()
        return len(self.output_names_), len(self.input_names_), len(self.disturbance_names_)

    def _module64(self) -> PhysicalModel:
        return self._module_as("float64")

    def _module_as(self, dtype: str) -> PhysicalModel:
        """Frozen CPU copy of the model in ``dtype`` (cached until the next fit/load)."""
        if dtype not in ("float64", "float32"):
            raise SurrogateError(f"dtype: expected 'float64' or 'float32', received {dtype!r}")
        cache: dict[str, PhysicalModel] | None = getattr(self, "_copies", None)
        if cache is None:
            cache = self._copies = {}
        m = cache.get(dtype)
        if m is None:
            m = copy.deepcopy(self._check_fitted()).to(getattr(torch, dtype)).cpu().eval()
            m.set_normalizer(self.normalizer_)
            for prm in m.parameters():
                prm.requires_grad_(False)
            cache[dtype] = m
        return m

    def _set_module(
        self, module: PhysicalModel, names: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
    ) -> None:
        self.module_ = module.float().cpu().eval()
        self.normalizer_ = module.normalizer()
        self.output_names_, self.input_names_, self.disturbance_names_ = names
        self._copies = {}

    # --------------------------------------------------------------------------------- fit
    def fit(self, dataset: TrajectoryDataset, training: TrainConfig | None = None) -> Surrogate:
        r"""Fit normalisation and weights on the ``train`` trajectories (early stopping on ``val``).

        Parameters
        ----------
        dataset : TrajectoryDataset
            Trajectories with ``train`` (required) and ``val`` (optional) labels.
        training : TrainConfig, optional
            Optimiser settings; default :class:`TrainConfig()` (1000 epochs as in the paper).

        Returns
        -------
        Surrogate
            ``self``.
        """
        if not isinstance(dataset, TrajectoryDataset):
            raise SurrogateError(f"dataset: expected a TrajectoryDataset, received {type(dataset).__name__}")
        cfg = training if training is not None else TrainConfig()
        if not isinstance(cfg, TrainConfig):
            raise SurrogateError(f"training: expected a TrainConfig, received {type(cfg).__name__}")
        tr = dataset.select("train")
        va = dataset.select("val") if "val" in dataset.split else None
        ny, nu, nd = tr.sizes
        if cfg.output_weights is not None and len(cfg.output_weights) != ny:
            raise SurrogateError(
                f"output_weights: expected {ny} weights (one per output), received {len(cfg.output_weights)}"
            )
        norm = Normalizer.fit(tr.y, tr.u, tr.d, self.config.normalization)
        module = PhysicalModel(build_network(self.config, ny, nu, nd), norm)
        dev = resolve_device(cfg.device)
        module.to(dev)
        t0 = time.perf_counter()
        lags = self.config.lags
        if self.config.kind == "linear" and cfg.closed_form:
            w = make_windows(module, tr.y, tr.u, tr.d, lags, 1, device=dev)
            loss = fit_linear_least_squares(module, w, cfg.ridge)
            hist = History(train_loss=[loss], best_epoch=0, device=str(dev), method="least-squares")
            if va is not None:
                from surrogates.training import _eval_loss

                wv = make_windows(module, va.y, va.u, va.d, lags, int(cfg.val_horizon or 1), device=dev)
                hist.val_loss.append(_eval_loss(module, wv, int(cfg.val_horizon or 1)))
                hist.best_val_loss = hist.val_loss[-1]
            hist.seconds = hist.seconds_per_epoch = time.perf_counter() - t0
        else:
            w = make_windows(module, tr.y, tr.u, tr.d, lags, cfg.rollout_horizon, device=dev)
            w_val = (make_windows(module, va.y, va.u, va.d, lags, int(cfg.val_horizon or 1), device=dev)
                     if va is not None else None)
            hist = train(module, w, w_val, cfg)
        self._set_module(module, (dataset.output_names, dataset.input_names, dataset.disturbance_names))
        self.history_ = hist
        self.metadata_: dict[str, Any] = {
            "dataset": dict(dataset.metadata), "train_config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
            "history": hist.to_dict(), "torch_version": torch.__version__, "fitted_unix": time.time(),
            "units": dict(dataset.units), "n_train_trajectories": tr.n_trajectories}
        return self

    # ---------------------------------------------------------------------------- predict
    def _inputs(self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike, u: ArrayLike, d: ArrayLike,
                batched: bool) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                        NDArray[np.float64], NDArray[np.float64]]:
        ny, nu, nd = self.sizes
        p, q, r = self.config.lags
        nd_ = 3 if batched else 2
        yp = _arr("y_past", y_past, nd_, ny, min_rows=p)
        up = _arr("u_past", u_past, nd_, nu, min_rows=q - 1)
        dp = _arr("d_past", d_past, nd_, nd, min_rows=r - 1)
        uu = _arr("u", u, nd_, nu)
        N = uu.shape[-2]
        if N < 1:
            raise SurrogateError("u: expected at least one step (N >= 1), received 0 rows")
        dd = _arr("d", d, nd_, nd, rows=N)
        yp = yp[..., yp.shape[-2] - p:, :]
        up = up[..., up.shape[-2] - (q - 1):, :]
        dp = dp[..., dp.shape[-2] - (r - 1):, :]
        return yp, up, dp, uu, dd

    def predict(
        self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike, u: ArrayLike, d: ArrayLike
    ) -> NDArray[np.float64]:
        r"""Multi-step prediction ``y[1..N]`` by rollout (physical units).

        Each step feeds the model's own predictions back as lagged outputs; ``u`` and ``d`` are given.
        Unbatched ``(rows, n)`` arrays, or batched ``(B, rows, n)`` arrays (then all five batched).

        Returns
        -------
        ndarray
            ``(N, ny)`` or ``(B, N, ny)``.
        """
        module = self._check_fitted()
        batched = np.ndim(y_past) == 3
        arrs = self._inputs(y_past, u_past, d_past, u, d, batched)
        dt = module.y_offset.dtype
        with torch.no_grad():
            out = module.rollout(*(torch.as_tensor(a, dtype=dt) for a in arrs))
        return out.double().numpy()

    # -------------------------------------------------------------------------- linearize
    def linearize(self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike, u: ArrayLike, d: ArrayLike,
                  dtype: str = "float64") -> Linearization:
        r"""LTV-ARX model along the rollout of ``u`` (linear and MLP surrogates), float64.

        .. math::

            y[t+1] \approx \sum_{i<p} A_i[t] y[t-i] + \sum_{j<q} B_j[t] u[t-j] + \sum_{k<r} C_k[t] d[t-k] + e[t]

        One batched ``vmap(jacrev)`` call over the ``N`` windows of the rollout; exact at the
        trajectory (``e[t]`` makes the model reproduce ``Ȳ``). ``dtype="float32"`` trades
        accuracy (about 1e-6 relative) for speed; results are float64 arrays either way.

        Returns
        -------
        Linearization
            ``model`` is a ``qpmpc.ARXModel`` with a leading time axis ``N``; ``y_bar`` the rollout.
        """
        self._check_fitted()
        arrs = self._inputs(y_past, u_past, d_past, u, d, False)
        return ltv_arx(self._module_as(dtype), *arrs)

    def prediction_matrix(self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike, u: ArrayLike, d: ArrayLike,
                          mode: str = "auto", dtype: str = "float64") -> Linearization:
        r"""``Ȳ`` and ``G`` with :math:`Y \approx \bar Y + G (U - \bar U)` (any kind, float64).

        ``G`` is ``(N ny, N nu)``, stage-major (row ``t*ny + i`` is ``y_i[t+1]``, column
        ``s*nu + j`` is ``u_j[s]``); one ``jacrev`` (``mode="rev"``) or ``jacfwd`` (``"fwd"``) of the
        whole rollout; ``"ltv"`` (linear and MLP) chains the LTV-ARX matrices of
        :meth:`linearize` (same result, far cheaper); ``"auto"`` picks ``"ltv"`` for linear and MLP
        surrogates and otherwise the autograd mode with fewer passes. With ``"ltv"`` the result also
        carries the LTV-ARX ``model``.
        """
        self._check_fitted()
        arrs = self._inputs(y_past, u_past, d_past, u, d, False)
        if mode not in ("auto", "rev", "fwd", "ltv"):
            raise SurrogateError(f"mode: expected 'auto', 'rev', 'fwd' or 'ltv', received {mode!r}")
        if mode == "ltv" or (mode == "auto" and self.config.kind != "lstm"):
            return prediction_matrix_from_ltv(ltv_arx(self._module_as(dtype), *arrs))
        return prediction_matrix(self._module_as(dtype), *arrs, mode=mode)

    def to_arx(self) -> Any:
        """Return the LTI ``qpmpc.ARXModel`` of a linear surrogate (physical units)."""
        self._check_fitted()
        if self.config.kind != "linear":
            raise SurrogateError(
                f"kind: expected a 'linear' surrogate for to_arx, received {self.config.kind!r} (use linearize)"
            )
        from qpmpc import ARXModel

        ny, nu, nd = self.sizes
        p, q, r = self.config.lags
        lin = self.linearize(
            np.zeros((p, ny)), np.zeros((q - 1, nu)), np.zeros((r - 1, nd)), np.zeros((1, nu)), np.zeros((1, nd))
        )
        m = lin.model
        if not isinstance(m, ARXModel):
            raise SurrogateError(f"model: expected the LTV-ARX model of the linearisation, received {type(m).__name__}")
        e = cast(NDArray[np.float64], m.e)  # ARXModel fills a None ``e`` with zeros
        return ARXModel(m.A[0], m.B[0], m.C[0], e[0])

    # -------------------------------------------------------------------------- persist
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save weights, config, normalisation, signal names and metadata (see :func:`surrogates.save`)."""
        from surrogates.persist import save

        return save(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Surrogate:
        """Load a surrogate saved by :meth:`save` (``torch.load(weights_only=True)``: no code runs)."""
        from surrogates.persist import load

        return load(path)
