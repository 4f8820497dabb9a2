r"""Surrogate networks (Linear ARX, MLP, LSTM) with lags and stored normalisation.

All three predict outputs from lagged outputs ``y``, inputs ``u`` and disturbances ``d`` with the
lag convention of :class:`qpmpc.ARXModel` (``p, q, r`` lagged values, the paper's
``(M_x, M_u, M_d)``):

.. math::

    y[t+1] = f\big(y[t-p+1..t],\; u[t-q+1..t],\; d[t-r+1..t]\big)

* **linear**: :math:`f` affine (an ARX model); fitted in closed form or trained.
* **mlp**: :math:`f` a ``layers`` x ``hidden`` tanh MLP (paper: 4 x 256).
* **lstm**: an MLP encoder (``enc_layers`` x ``hidden``) maps the past window
  ``y[t-p+1..t], u[t-q+1..t-1], d[t-r+1..t-1]`` to the initial hidden and cell states; an LSTM
  cell (hidden/cell ``lstm_hidden``) is driven by ``[u[k], d[k]]`` for ``k = t, t+1, ...``; an MLP
  decoder (``dec_layers`` x ``hidden``) maps each hidden state to ``y[k+1]``.

With ``predict_delta`` the network output is the increment ``y[k+1] - y[k]`` (in normalised
units), which keeps the one-step map close to the identity for slow thermal states. It may be
given per output (a tuple of bools): increments for states such as temperatures, absolute values
for algebraic outputs such as powers, whose errors would otherwise integrate along a rollout.

Every network works in normalised units; :class:`PhysicalModel` wraps it with the
normalisation (``z = (x - offset) / scale`` per signal, stored as buffers) so that its methods
take and return physical units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from surrogates.errors import SurrogateError

__all__ = ["KINDS", "Normalizer", "PhysicalModel", "SurrogateConfig", "build_network"]

KINDS: tuple[str, ...] = ("linear", "mlp", "lstm")


@dataclass(frozen=True)
class SurrogateConfig:
    """Hyperparameters of a surrogate (frozen; validated on construction).

    Parameters
    ----------
    kind : {"linear", "mlp", "lstm"}
        Model family.
    lags : tuple of int
        ``(p, q, r)``: numbers of lagged outputs, inputs and disturbances (each >= 1).
    hidden : int
        Width of the MLP layers (paper: 256).
    layers : int
        Hidden layers of the MLP (paper: 4).
    enc_layers, dec_layers : int
        Hidden layers of the LSTM's encoder and decoder MLPs (paper: 2 each).
    lstm_hidden : int
        Dimension of the LSTM hidden and cell states (paper: 256).
    predict_delta : bool or tuple of bool
        Predict ``y[t+1] - y[t]`` instead of ``y[t+1]`` (normalised units), for every output or
        per output (a tuple of ``ny`` bools, checked against the data at fit time).
    normalization : {"standard", "minmax"}
        ``standard``: ``(x - mean) / std`` over the training set; ``minmax``: ``(x - min) /
        (max - min)`` onto ``[0, 1]``.
    seed : int
        Seed of the weight initialisation.

    Examples
    --------
    >>> SurrogateConfig("mlp", lags=(1, 5, 5)).lags
    (1, 5, 5)
    """

    kind: Literal["linear", "mlp", "lstm"] = "mlp"
    lags: tuple[int, int, int] = (1, 1, 1)
    hidden: int = 256
    layers: int = 4
    enc_layers: int = 2
    dec_layers: int = 2
    lstm_hidden: int = 256
    predict_delta: bool | tuple[bool, ...] = True
    normalization: Literal["standard", "minmax"] = "standard"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise SurrogateError(f"kind: expected one of {KINDS}, received {self.kind!r}")
        lags = tuple(self.lags)
        if len(lags) != 3 or not all(
            isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in lags
        ):
            raise SurrogateError(f"lags: expected three integers (p, q, r) >= 1, received {self.lags!r}")
        object.__setattr__(self, "lags", tuple(int(v) for v in lags))
        for name in ("hidden", "layers", "enc_layers", "dec_layers", "lstm_hidden"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SurrogateError(f"{name}: expected an integer >= 1, received {v!r}")
        pd = self.predict_delta
        if isinstance(pd, (list, tuple)):
            if not pd or not all(isinstance(v, (bool, np.bool_)) for v in pd):
                raise SurrogateError(f"predict_delta: expected a bool or a non-empty tuple of bools, received {pd!r}")
            object.__setattr__(self, "predict_delta", tuple(bool(v) for v in pd))
        elif not isinstance(pd, (bool, np.bool_)):
            raise SurrogateError(f"predict_delta: expected a bool or a tuple of bools, received {pd!r}")
        if self.normalization not in ("standard", "minmax"):
            raise SurrogateError(f"normalization: expected 'standard' or 'minmax', received {self.normalization!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise SurrogateError(f"seed: expected an integer, received {self.seed!r}")

    @property
    def p(self) -> int:
        return self.lags[0]

    @property
    def q(self) -> int:
        return self.lags[1]

    @property
    def r(self) -> int:
        return self.lags[2]

    @property
    def history(self) -> int:
        """Number of past samples a prediction needs: ``max(p, q, r)``."""
        return max(self.lags)


@dataclass(frozen=True, eq=False)
class Normalizer:
    """Per-signal affine normalisation ``z = (x - offset) / scale``.

    Parameters
    ----------
    y_offset, y_scale, u_offset, u_scale, d_offset, d_scale : ndarray
        ``(ny,)``, ``(nu,)``, ``(nd,)`` offsets and positive scales.
    kind : str
        How they were obtained (``"standard"`` or ``"minmax"``).

    Examples
    --------
    >>> import numpy as np
    >>> n = Normalizer.fit(np.array([[1.0], [3.0]]), np.array([[0.0], [1.0]]), np.zeros((2, 0)))
    >>> float(n.y_offset[0]), float(n.y_scale[0])
    (2.0, 1.0)
    """

    y_offset: NDArray[np.float64]
    y_scale: NDArray[np.float64]
    u_offset: NDArray[np.float64]
    u_scale: NDArray[np.float64]
    d_offset: NDArray[np.float64]
    d_scale: NDArray[np.float64]
    kind: str = "standard"

    @classmethod
    def fit(
        cls,
        y: NDArray[np.float64],
        u: NDArray[np.float64],
        d: NDArray[np.float64],
        kind: str = "standard",
    ) -> Normalizer:
        """Statistics over the rows of ``(n, ny)``, ``(n, nu)``, ``(n, nd)`` samples.

        A constant signal gets scale 1 (so it maps to 0 instead of dividing by zero).
        """
        def stats(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            x = np.asarray(x, dtype=np.float64)
            if x.shape[-1] == 0:
                return np.zeros(0), np.ones(0)
            x = x.reshape(-1, x.shape[-1])
            if kind == "standard":
                off, sc = x.mean(0), x.std(0)
            elif kind == "minmax":
                off, sc = x.min(0), x.max(0) - x.min(0)
            else:
                raise SurrogateError(f"kind: expected 'standard' or 'minmax', received {kind!r}")
            sc = np.where(sc > 1e-12 * np.maximum(1.0, np.abs(off)), sc, 1.0)
            return off, sc

        yo, ys = stats(y)
        uo, us = stats(u)
        do, ds = stats(d)
        return cls(yo, ys, uo, us, do, ds, kind)

    def to_dict(self) -> dict[str, list[float] | str]:
        """Plain-Python form (for persistence)."""
        out: dict[str, list[float] | str] = {k: [float(v) for v in getattr(self, k)] for k in _NORM_FIELDS}
        out["kind"] = self.kind
        return out

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> Normalizer:
        def arr(k: str) -> NDArray[np.float64]:
            return np.asarray(d[k], dtype=np.float64)

        return cls(arr("y_offset"), arr("y_scale"), arr("u_offset"), arr("u_scale"), arr("d_offset"), arr("d_scale"),
                   kind=str(d["kind"]))


_NORM_FIELDS = ("y_offset", "y_scale", "u_offset", "u_scale", "d_offset", "d_scale")


def _delta_mask(config: SurrogateConfig, ny: int) -> Tensor:
    pd = config.predict_delta
    if isinstance(pd, tuple):
        if len(pd) != ny:
            raise SurrogateError(f"predict_delta: expected {ny} flags (one per output), received {len(pd)}")
        return torch.tensor([float(v) for v in pd])
    return torch.full((ny,), float(bool(pd)))


def _mlp(n_in: int, hidden: int, layers: int, n_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    width = n_in
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.Tanh()]
        width = hidden
    mods.append(nn.Linear(width, n_out))
    return nn.Sequential(*mods)


class ARXNet(nn.Module):
    """One-step network ``y[t+1] = f(window)`` (linear or MLP), normalised units."""

    recurrent = False
    delta_mask: Tensor  # buffer registered in __init__

    def __init__(self, config: SurrogateConfig, ny: int, nu: int, nd: int) -> None:
        super().__init__()
        self.p, self.q, self.r = config.lags
        self.ny, self.nu, self.nd = ny, nu, nd
        self.register_buffer("delta_mask", _delta_mask(config, ny), persistent=False)  # derived from the config
        n_in = self.p * ny + self.q * nu + self.r * nd
        if config.kind == "linear":
            self.net: nn.Module = nn.Linear(n_in, ny)
        else:
            self.net = _mlp(n_in, config.hidden, config.layers, ny)

    def step_flat(self, z: Tensor, y_now: Tensor) -> Tensor:
        """``z``: ``(..., n_in)`` flattened window ``[y-window, u-window, d-window]`` (each chronological)."""
        out = self.net(z)
        return out + self.delta_mask * y_now

    def step(self, yw: Tensor, uw: Tensor, dw: Tensor) -> Tensor:
        """One step from windows ``(B, p, ny)``, ``(B, q, nu)``, ``(B, r, nd)`` (chronological)."""
        z = torch.cat([yw.flatten(-2), uw.flatten(-2), dw.flatten(-2)], dim=-1)
        return self.step_flat(z, yw[..., -1, :])

    def rollout(self, y_past: Tensor, u_past: Tensor, d_past: Tensor, u: Tensor, d: Tensor) -> Tensor:
        """Return ``(B, N, ny)`` outputs ``y[1..N]``.

        From ``(B, p, ny)``, ``(B, q-1, nu)``, ``(B, r-1, nd)`` pasts and ``(B, N, ·)`` futures.
        """
        us = torch.cat([u_past, u], dim=-2)
        ds = torch.cat([d_past, d], dim=-2)
        ys = [y_past[..., i, :] for i in range(self.p)]
        out = []
        for t in range(u.shape[-2]):
            yw = torch.stack(ys[len(ys) - self.p:], dim=-2)
            y_next = self.step(yw, us[..., t:t + self.q, :], ds[..., t:t + self.r, :])
            ys.append(y_next)
            out.append(y_next)
        return torch.stack(out, dim=-2)


class LSTMNet(nn.Module):
    r"""Encoder MLP -> LSTM cell driven by ``[u, d]`` -> decoder MLP, normalised units.

    The cell is written out (``gates = W_x x + W_h h + b``) so that ``torch.func`` transforms
    apply without special batching rules:

    .. math::

        i, f, g, o = \sigma, \sigma, \tanh, \sigma\,(W_x [u_k, d_k] + W_h h_k + b),\quad
        c_{k+1} = f c_k + i g,\quad h_{k+1} = o \tanh c_{k+1}
    """

    recurrent = True
    delta_mask: Tensor  # buffer registered in __init__

    def __init__(self, config: SurrogateConfig, ny: int, nu: int, nd: int) -> None:
        super().__init__()
        self.p, self.q, self.r = config.lags
        self.ny, self.nu, self.nd = ny, nu, nd
        self.register_buffer("delta_mask", _delta_mask(config, ny), persistent=False)  # derived from the config
        self.hs = config.lstm_hidden
        n_enc = self.p * ny + (self.q - 1) * nu + (self.r - 1) * nd
        self.encoder = _mlp(n_enc, config.hidden, config.enc_layers, 2 * self.hs)
        self.cell_x = nn.Linear(nu + nd, 4 * self.hs)
        self.cell_h = nn.Linear(self.hs, 4 * self.hs, bias=False)
        self.decoder = _mlp(self.hs, config.hidden, config.dec_layers, ny)

    def rollout(self, y_past: Tensor, u_past: Tensor, d_past: Tensor, u: Tensor, d: Tensor) -> Tensor:
        """Roll out ``(B, N, ny)`` outputs; same signature as :meth:`ARXNet.rollout`."""
        z = torch.cat([y_past.flatten(-2), u_past.flatten(-2), d_past.flatten(-2)], dim=-1)
        hc = torch.tanh(self.encoder(z))
        h, c = hc[..., :self.hs], hc[..., self.hs:]
        xs = self.cell_x(torch.cat([u, d], dim=-1))  # (B, N, 4 hs): one matmul for the whole horizon
        y = y_past[..., -1, :]
        out = []
        for t in range(u.shape[-2]):
            gates = xs[..., t, :] + self.cell_h(h)
            i, f, g, o = gates.chunk(4, dim=-1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c)
            dy = self.decoder(h)
            y = self.delta_mask * y + dy
            out.append(y)
        return torch.stack(out, dim=-2)


def build_network(config: SurrogateConfig, ny: int, nu: int, nd: int) -> ARXNet | LSTMNet:
    """Build the normalised-units network of ``config`` (weights seeded by ``config.seed``)."""
    gen_state = torch.random.get_rng_state()
    torch.manual_seed(int(config.seed))
    try:
        return LSTMNet(config, ny, nu, nd) if config.kind == "lstm" else ARXNet(config, ny, nu, nd)
    finally:
        torch.random.set_rng_state(gen_state)


class PhysicalModel(nn.Module):
    """A network with its normalisation: every method takes and returns physical units.

    Buffers ``y_offset, y_scale, u_offset, ...`` hold the :class:`Normalizer`, so they travel
    with ``state_dict`` and ``.double()``.
    """

    # buffers registered in __init__ (one per ``_NORM_FIELDS`` entry)
    y_offset: Tensor
    y_scale: Tensor
    u_offset: Tensor
    u_scale: Tensor
    d_offset: Tensor
    d_scale: Tensor

    def __init__(self, net: ARXNet | LSTMNet, normalizer: Normalizer) -> None:
        super().__init__()
        self.net = net
        self.normalizer_kind = str(normalizer.kind)
        for k in _NORM_FIELDS:
            self.register_buffer(k, torch.as_tensor(getattr(normalizer, k), dtype=torch.float32))
        self.exact_normalizer = normalizer

    def set_normalizer(self, normalizer: Normalizer) -> None:
        """Copy ``normalizer`` into the buffers (in their dtype: exact for a float64 model)."""
        self.exact_normalizer = normalizer
        self.normalizer_kind = str(normalizer.kind)
        for k in _NORM_FIELDS:
            buf = getattr(self, k)
            buf.copy_(torch.as_tensor(getattr(normalizer, k), dtype=buf.dtype))

    @property
    def recurrent(self) -> bool:
        return bool(self.net.recurrent)

    def normalizer(self) -> Normalizer:
        """Return the float64 normaliser this model was built with (or last given)."""
        return self.exact_normalizer

    def norm(self, y: Tensor, u: Tensor, d: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return ((y - self.y_offset) / self.y_scale, (u - self.u_offset) / self.u_scale,
                (d - self.d_offset) / self.d_scale)

    def rollout_normalized(self, y_past: Tensor, u_past: Tensor, d_past: Tensor, u: Tensor, d: Tensor) -> Tensor:
        return self.net.rollout(y_past, u_past, d_past, u, d)

    def rollout(self, y_past: Tensor, u_past: Tensor, d_past: Tensor, u: Tensor, d: Tensor) -> Tensor:
        """Physical-units rollout ``(..., N, ny)``; see :meth:`ARXNet.rollout` for the shapes."""
        yp = (y_past - self.y_offset) / self.y_scale
        up = (u_past - self.u_offset) / self.u_scale
        dp = (d_past - self.d_offset) / self.d_scale
        un = (u - self.u_offset) / self.u_scale
        dn = (d - self.d_offset) / self.d_scale
        return self.net.rollout(yp, up, dp, un, dn) * self.y_scale + self.y_offset

    def step_flat(self, z: Tensor) -> Tensor:
        """Physical one-step map of a flattened window ``[y-window, u-window, d-window]`` (ARX kinds only)."""
        net = self.net
        if not isinstance(net, ARXNet):
            raise SurrogateError("model: expected a linear or mlp surrogate for a one-step map, received an lstm")
        ny, nu, nd, p, q, r = net.ny, net.nu, net.nd, net.p, net.q, net.r
        yw = z[..., : p * ny].unflatten(-1, (p, ny))
        uw = z[..., p * ny: p * ny + q * nu].unflatten(-1, (q, nu))
        dw = z[..., p * ny + q * nu:].unflatten(-1, (r, nd))
        yn, un, dn = self.norm(yw, uw, dw)
        return net.step(yn, un, dn) * self.y_scale + self.y_offset

