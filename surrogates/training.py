r"""Training: windows of trajectories, Adam on the (multi-step) MSE, early stopping.

Loss over windows ``w`` starting at ``t_w`` (normalised units, ``H`` = ``rollout_horizon``):

.. math::

    L = \frac{1}{|W| H n_y} \sum_{w} \sum_{h=1}^{H} \lVert \hat y_w[t_w+h] - y_w[t_w+h] \rVert^2

where :math:`\hat y` is the model's rollout from the true past, driven by the recorded inputs
and disturbances (``H = 1``: one-step loss). Linear models may instead be fitted in closed form
(ridge-regularised least squares on the one-step loss).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from surrogates.errors import SurrogateError
from surrogates.models import PhysicalModel

__all__ = [
    "History",
    "TrainConfig",
    "Windows",
    "fit_linear_least_squares",
    "horizon_at",
    "make_windows",
    "resolve_device",
    "train",
]


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (frozen; validated on construction).

    Parameters
    ----------
    epochs : int
        Maximum passes over the training windows (paper: 1000).
    lr : float
        Adam learning rate (paper: 1e-3).
    batch_size : int
        Windows per mini-batch.
    rollout_horizon : int
        ``H`` steps of the training loss (1: one-step).
    val_horizon : int, optional
        Steps of the validation loss used for early stopping; default ``rollout_horizon``.
    patience : int, optional
        Stop after this many epochs without a validation improvement (``None``: never).
    weight_decay : float
        Adam weight decay.
    windows_per_epoch : int, optional
        Sample this many training windows per epoch (default: all).
    seed : int
        Seed of shuffling and sampling.
    device : {"auto", "cpu", "cuda"}
        ``auto``: CUDA when available, else CPU.
    progress : bool
        Print one line per epoch to stderr.
    closed_form : bool
        Fit linear models by least squares instead of Adam.
    ridge : float
        Tikhonov weight of the least-squares fit (normalised units).
    lr_schedule : {None, "cosine", "step", "plateau"}
        Learning-rate decay (default ``None``: constant ``lr``). ``cosine``: from ``lr`` to
        ``lr_min`` over ``epochs`` (:class:`torch.optim.lr_scheduler.CosineAnnealingLR`);
        ``step``: times ``lr_gamma`` every ``lr_step`` epochs; ``plateau``: times ``lr_gamma``
        after ``lr_step`` epochs without a validation improvement (floor ``lr_min``).
    lr_min : float
        Final / smallest learning rate of the schedule.
    lr_step : int
        Period (``step``) or patience (``plateau``) of the schedule, in epochs.
    lr_gamma : float
        Decay factor of ``step`` and ``plateau``, in (0, 1).
    grad_clip : float, optional
        Clip the gradient's global 2-norm to this value (``None``: no clipping).
    horizon_warmup : int
        Curriculum: the loss horizon grows linearly from 1 to ``rollout_horizon`` over the first
        ``horizon_warmup`` epochs (0: full horizon from the start).
    output_weights : tuple of float, optional
        Per-output weights of the training loss (one per output, non-negative, not all zero;
        normalised to mean 1), e.g. ``(std / range) ** 2`` to train on the min-max metric of a
        z-score model. The validation loss stays unweighted. ``None``: equal weights.

    Examples
    --------
    >>> TrainConfig(epochs=5, rollout_horizon=4).val_horizon
    4
    """

    epochs: int = 1000
    lr: float = 1e-3
    batch_size: int = 256
    rollout_horizon: int = 1
    val_horizon: int | None = None
    patience: int | None = 50
    weight_decay: float = 0.0
    windows_per_epoch: int | None = None
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    progress: bool = True
    closed_form: bool = True
    ridge: float = 1e-8
    lr_schedule: Literal["cosine", "step", "plateau"] | None = None
    lr_min: float = 0.0
    lr_step: int = 10
    lr_gamma: float = 0.5
    grad_clip: float | None = None
    horizon_warmup: int = 0
    output_weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "rollout_horizon"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SurrogateError(f"{name}: expected an integer >= 1, received {v!r}")
        for name in ("val_horizon", "patience", "windows_per_epoch"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
                raise SurrogateError(f"{name}: expected None or an integer >= 1, received {v!r}")
        if self.val_horizon is None:
            object.__setattr__(self, "val_horizon", self.rollout_horizon)
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise SurrogateError(f"lr: expected a positive number, received {self.lr!r}")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise SurrogateError(f"weight_decay: expected a non-negative number, received {self.weight_decay!r}")
        if not (math.isfinite(self.ridge) and self.ridge >= 0):
            raise SurrogateError(f"ridge: expected a non-negative number, received {self.ridge!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise SurrogateError(f"device: expected 'auto', 'cpu' or 'cuda', received {self.device!r}")
        if self.lr_schedule not in (None, "cosine", "step", "plateau"):
            raise SurrogateError(
                f"lr_schedule: expected None, 'cosine', 'step' or 'plateau', received {self.lr_schedule!r}"
            )
        if isinstance(self.lr_min, bool) or not isinstance(self.lr_min, (int, float)) or not (
                math.isfinite(self.lr_min) and 0 <= self.lr_min <= self.lr):
            raise SurrogateError(f"lr_min: expected a number in [0, lr = {self.lr}], received {self.lr_min!r}")
        if isinstance(self.lr_step, bool) or not isinstance(self.lr_step, (int, np.integer)) or self.lr_step < 1:
            raise SurrogateError(f"lr_step: expected an integer >= 1, received {self.lr_step!r}")
        if isinstance(self.lr_gamma, bool) or not isinstance(self.lr_gamma, (int, float)) or not 0 < self.lr_gamma < 1:
            raise SurrogateError(f"lr_gamma: expected a number in (0, 1), received {self.lr_gamma!r}")
        if self.grad_clip is not None and (
            isinstance(self.grad_clip, bool)
            or not isinstance(self.grad_clip, (int, float))
            or not (math.isfinite(self.grad_clip) and self.grad_clip > 0)
        ):
            raise SurrogateError(f"grad_clip: expected None or a positive number, received {self.grad_clip!r}")
        hw = self.horizon_warmup
        if isinstance(hw, bool) or not isinstance(hw, (int, np.integer)) or hw < 0:
            raise SurrogateError(f"horizon_warmup: expected an integer >= 0, received {hw!r}")
        if self.output_weights is not None:
            ow = self.output_weights
            try:
                if isinstance(ow, (str, bytes, Mapping)):  # iterable, but not a sequence of weights
                    raise TypeError
                vals = tuple(float(v) for v in ow)
            except (TypeError, ValueError):
                raise SurrogateError(f"output_weights: expected None or a tuple of numbers, received {ow!r}") from None
            if (not vals or any(isinstance(v, bool) for v in ow) or not all(math.isfinite(v) and v >= 0 for v in vals)
                    or sum(vals) == 0):
                raise SurrogateError(
                    f"output_weights: expected non-negative finite numbers, not all zero, received {ow!r}"
                )
            object.__setattr__(self, "output_weights", vals)


@dataclass
class History:
    """What training did: losses, learning rate and loss horizon per epoch (normalised MSE), best epoch, timing."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    horizon: list[int] = field(default_factory=list)
    best_epoch: int = -1
    best_val_loss: float = math.inf
    stopped_early: bool = False
    seconds: float = 0.0
    seconds_per_epoch: float = 0.0
    device: str = "cpu"
    method: str = "adam"

    def to_dict(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def resolve_device(device: str) -> torch.device:
    """``"auto"`` -> CUDA when available else CPU; ``"cuda"`` without CUDA raises."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise SurrogateError(
            "device: expected an available device, received 'cuda' but torch.cuda.is_available() is False"
        )
    return torch.device(device)


@dataclass(frozen=True, eq=False)
class Windows:
    """Normalised trajectories and the ``(trajectory, start)`` index of every window.

    ``y`` ``(K, T+1, ny)``, ``u`` ``(K, T, nu)``, ``d`` ``(K, T, nd)`` tensors; ``k``, ``t``
    ``(W,)`` index tensors; a window at ``t`` uses the past ``y[t-p+1..t]``, ``u[t-q+1..t-1]``,
    ``d[t-r+1..t-1]`` and the future ``u, d[t..t+H-1]``, target ``y[t+1..t+H]``.
    """

    y: Tensor
    u: Tensor
    d: Tensor
    k: Tensor
    t: Tensor
    lags: tuple[int, int, int]
    horizon: int

    @property
    def count(self) -> int:
        return int(self.k.shape[0])

    def gather(
        self, idx: Tensor | None = None, horizon: int | None = None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(y_past, u_past, d_past, u, d, target)`` of the windows ``idx`` (default all)."""
        p, q, r = self.lags
        H = self.horizon if horizon is None else horizon
        k = self.k if idx is None else self.k[idx]
        t = self.t if idx is None else self.t[idx]
        dev = k.device
        kk = k[:, None]

        def ar(a: int, b: int) -> Tensor:
            return torch.arange(a, b, device=dev)[None, :] + t[:, None]

        y_past = self.y[kk, ar(-p + 1, 1)]
        u_past = self.u[kk, ar(-q + 1, 0)]
        d_past = self.d[kk, ar(-r + 1, 0)]
        fut = ar(0, H)
        return y_past, u_past, d_past, self.u[kk, fut], self.d[kk, fut], self.y[kk, fut + 1]


def make_windows(
    model: PhysicalModel,
    y: NDArray[np.float64],
    u: NDArray[np.float64],
    d: NDArray[np.float64],
    lags: tuple[int, int, int],
    horizon: int,
    *,
    stride: int = 1,
    device: torch.device | None = None,
    dtype: torch.dtype = torch.float32,
) -> Windows:
    """Normalise trajectories with ``model``'s normaliser and index every full window.

    Raises
    ------
    SurrogateError
        When the trajectories are too short for the lags plus ``horizon``.
    """
    T = u.shape[1]
    t0 = max(lags) - 1
    starts = np.arange(t0, T - horizon + 1, stride)
    if starts.size == 0:
        raise SurrogateError(
            f"horizon: expected trajectories of at least max(lags) - 1 + horizon = {t0 + horizon} steps, "
            f"received {T} steps (lags {lags}, horizon {horizon})"
        )
    dev = device or torch.device("cpu")
    buf = model.y_offset
    with torch.no_grad():
        yn, un, dn = model.norm(*(torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=buf.dtype, device=buf.device)
                                  for a in (y, u, d)))
    K = y.shape[0]
    kk = np.repeat(np.arange(K), starts.size)
    tt = np.tile(starts, K)
    return Windows(yn.to(dev, dtype), un.to(dev, dtype), dn.to(dev, dtype), torch.as_tensor(kk, device=dev),
                   torch.as_tensor(tt, device=dev), (*lags,), int(horizon))


def fit_linear_least_squares(model: PhysicalModel, windows: Windows, ridge: float = 1e-8) -> float:
    r"""Set a linear model's weights to the one-step least-squares solution; returns the train MSE.

    Solves :math:`\min_{W,b} \lVert Z W^T + b - Y \rVert^2 + \lambda \lVert W \rVert^2` in
    float64 over all windows (``Y`` the normalised target or increment).
    """
    net = model.net
    lin = getattr(net, "net", None)
    if not isinstance(lin, torch.nn.Linear):
        raise SurrogateError("model: expected a linear surrogate for the least-squares fit")
    y_past, u_past, d_past, u, d, target = windows.gather(horizon=1)
    uw = torch.cat([u_past, u[:, :1]], dim=1)
    dw = torch.cat([d_past, d[:, :1]], dim=1)
    Z = torch.cat([y_past.flatten(1), uw.flatten(1), dw.flatten(1)], dim=1).double()
    Y = target[:, 0].double()
    Y = Y - net.delta_mask.double() * y_past[:, -1].double()
    Z1 = torch.cat([Z, torch.ones(Z.shape[0], 1, dtype=Z.dtype, device=Z.device)], dim=1)
    reg = ridge * Z1.shape[0] * torch.eye(Z1.shape[1], dtype=Z.dtype, device=Z.device)
    reg[-1, -1] = 0.0
    sol = torch.linalg.solve(Z1.T @ Z1 + reg, Z1.T @ Y)
    with torch.no_grad():
        lin.weight.copy_(sol[:-1].T.to(lin.weight.dtype))
        lin.bias.copy_(sol[-1].to(lin.bias.dtype))
    return float(((Z1 @ sol - Y) ** 2).mean())


def _loss(model: PhysicalModel, batch: tuple[Tensor, ...], weights: Tensor | None = None) -> Tensor:
    y_past, u_past, d_past, u, d, target = batch
    pred = model.rollout_normalized(y_past, u_past, d_past, u, d)
    if weights is None:
        return torch.mean((pred - target) ** 2)
    return torch.mean((pred - target) ** 2 * weights)


def horizon_at(config: TrainConfig, epoch: int) -> int:
    """Loss horizon of ``epoch`` (0-based) under the ``horizon_warmup`` curriculum.

    >>> [horizon_at(TrainConfig(rollout_horizon=10, horizon_warmup=4), e) for e in range(6)]
    [1, 4, 7, 10, 10, 10]
    """
    H, n = int(config.rollout_horizon), int(config.horizon_warmup)
    if n <= 1 or epoch >= n - 1:
        return H
    return 1 + round((H - 1) * epoch / (n - 1))


def _scheduler(
    opt: torch.optim.Optimizer, config: TrainConfig
) -> torch.optim.lr_scheduler.LRScheduler | torch.optim.lr_scheduler.ReduceLROnPlateau | None:
    sched = torch.optim.lr_scheduler
    if config.lr_schedule == "cosine":
        return sched.CosineAnnealingLR(opt, T_max=max(int(config.epochs) - 1, 1), eta_min=config.lr_min)
    if config.lr_schedule == "step":
        return sched.StepLR(opt, step_size=int(config.lr_step), gamma=config.lr_gamma)
    if config.lr_schedule == "plateau":
        # torch lowers the rate after ``patience + 1`` epochs without improvement
        return sched.ReduceLROnPlateau(
            opt, factor=config.lr_gamma, patience=int(config.lr_step) - 1, min_lr=config.lr_min
        )
    return None


def _eval_loss(model: PhysicalModel, windows: Windows, horizon: int, batch: int = 4096) -> float:
    total, n = 0.0, 0
    with torch.no_grad():
        for s in range(0, windows.count, batch):
            idx = torch.arange(s, min(s + batch, windows.count), device=windows.k.device)
            b = windows.gather(idx, horizon)
            total += float(_loss(model, b)) * idx.numel()
            n += idx.numel()
    return total / max(n, 1)


def train(
    model: PhysicalModel,
    train_windows: Windows,
    val_windows: Windows | None,
    config: TrainConfig,
) -> History:
    """Train ``model`` in place (Adam, MSE, mini-batches, early stopping with best-weights restore).

    Deterministic on CPU for a given ``config.seed`` (shuffling uses its own generator; weights
    come seeded from :class:`~surrogates.SurrogateConfig`).
    """
    dev = train_windows.k.device
    hist = History(device=str(dev))
    t_start = time.perf_counter()
    gen = torch.Generator(device="cpu").manual_seed(int(config.seed))
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    sched = _scheduler(opt, config)
    weights = None
    if config.output_weights is not None:
        ny = int(train_windows.y.shape[-1])
        if len(config.output_weights) != ny:
            raise SurrogateError(
                f"output_weights: expected {ny} weights (one per output), received {len(config.output_weights)}"
            )
        wt = torch.as_tensor(config.output_weights, dtype=train_windows.y.dtype, device=dev)
        weights = wt * (ny / wt.sum())
    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    since_best = 0
    W = train_windows.count
    per_epoch = min(W, config.windows_per_epoch or W)
    for epoch in range(config.epochs):
        model.train()
        perm = torch.randperm(W, generator=gen)[:per_epoch].to(dev)
        H = horizon_at(config, epoch)
        total = 0.0
        for s in range(0, per_epoch, config.batch_size):
            idx = perm[s:s + config.batch_size]
            loss = _loss(model, train_windows.gather(idx, H), weights)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
            opt.step()
            total += float(loss.detach()) * idx.numel()
        tr = total / per_epoch
        model.eval()
        va = _eval_loss(model, val_windows, int(config.val_horizon or 1)) if val_windows is not None else tr
        hist.train_loss.append(tr)
        hist.val_loss.append(va)
        hist.lr.append(float(opt.param_groups[0]["lr"]))
        hist.horizon.append(H)
        if not math.isfinite(tr):
            raise SurrogateError(
                f"training diverged at epoch {epoch}: train loss {tr}; lower lr (received {config.lr})"
            )
        lr_now = hist.lr[-1]
        # without a validation split the yardstick is the training loss, whose horizon grows during
        # the warm-up: losses of different horizons are not compared (latest weights kept until then)
        comparable = val_windows is not None or H == config.rollout_horizon
        if isinstance(sched, torch.optim.lr_scheduler.ReduceLROnPlateau):  # lr_schedule == "plateau"
            if comparable:
                sched.step(va)
        elif sched is not None:
            sched.step()
        if not comparable:
            hist.best_val_loss, hist.best_epoch, since_best = math.inf, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        elif va < hist.best_val_loss:
            hist.best_val_loss, hist.best_epoch, since_best = va, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            since_best += 1
        if config.progress:
            print(
                f"[train] epoch {epoch + 1}/{config.epochs}  train {tr:.3e}  val {va:.3e}  "
                f"best {hist.best_val_loss:.3e}"
                f" @ {hist.best_epoch + 1}  H {H}  lr {lr_now:.2e}  {time.perf_counter() - t_start:.1f} s",
                file=sys.stderr,
                flush=True,
            )
        if config.patience is not None and since_best >= config.patience:
            hist.stopped_early = True
            break
    model.load_state_dict(best_state)
    hist.seconds = time.perf_counter() - t_start
    hist.seconds_per_epoch = hist.seconds / max(len(hist.train_loss), 1)
    return hist
