r"""Batched linearisation of a surrogate along a trajectory with ``torch.func`` (DESIGN section 4).

At the warm start :math:`\bar U = (\bar u[0..N-1])` with rollout :math:`\bar Y = F(\bar U)`:

* **LTV-ARX** (linear, MLP): with window :math:`\bar z[t] = (\bar y[t-p+1..t], \bar u[t-q+1..t],
  d[t-r+1..t])` on the rollout, one ``vmap(jacrev(f))`` call over the ``N`` windows gives
  :math:`J[t] = \partial f/\partial z\,(\bar z[t])`, split into

  .. math::

      y[t+1] \approx \sum_{i<p} A_i[t]\,y[t-i] + \sum_{j<q} B_j[t]\,u[t-j] + \sum_{k<r} C_k[t]\,d[t-k] + e[t],
      \qquad e[t] = \bar y[t+1] - J[t]\,\bar z[t]

  (physical units, ``qpmpc.ARXModel`` with a leading time axis).
* **Prediction matrix** (any model, the LSTM's form): :math:`Y \approx \bar Y + G (U - \bar U)`
  with :math:`G = \partial\,\mathrm{vec}\,F / \partial\,\mathrm{vec}\,U` of shape ``(N ny, N nu)``
  (stage-major), from one ``jacrev`` or ``jacfwd`` of the whole rollout (whichever has fewer
  passes: ``N ny`` vs ``N nu``).
* **Objective and gradient** of DESIGN section 3 on the nonlinear rollout (the GDM/SLSQP baselines).

Everything runs in float64 on a double copy of the model; numpy in, numpy out.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch.func import jacfwd, jacrev, vmap

from surrogates.errors import SurrogateError
from surrogates.models import ARXNet, PhysicalModel

if TYPE_CHECKING:  # qpmpc is imported where a model is built
    from qpmpc.arx import ARXModel

__all__ = ["Linearization", "ltv_arx", "prediction_matrix", "prediction_matrix_from_ltv"]


@dataclass(frozen=True, eq=False)
class Linearization:
    r"""Result of a linearisation along ``(Ū, d)``.

    Attributes
    ----------
    y_bar : ndarray
        ``(N, ny)`` rollout :math:`\\bar Y`.
    u_bar : ndarray
        ``(N, nu)`` the inputs linearised about.
    model : qpmpc.ARXModel or None
        LTV-ARX model (``A (N, p, ny, ny)``, ``B (N, q, ny, nu)``, ``C (N, r, ny, nd)``, ``e (N, ny)``);
        ``None`` when only ``G`` was asked for.
    G : ndarray or None
        ``(N*ny, N*nu)`` prediction matrix, ``None`` when not computed.
    """

    y_bar: NDArray[np.float64]
    u_bar: NDArray[np.float64]
    model: ARXModel | None = None
    G: NDArray[np.float64] | None = None


def _load_forward_ad() -> None:
    """Import torch's forward-AD decompositions once, handling their known deprecation warning.

    ``torch.autograd.forward_ad`` loads ``torch._decomp.decompositions_for_jvp`` on first use, which
    calls ``torch.jit.script`` and emits ``DeprecationWarning: torch.jit.script is deprecated``
    (torch 2.13). It is torch-internal and harmless; we import it here with exactly that warning
    silenced so user code running with ``-W error`` is not broken by ``jacfwd``.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`torch\.jit\.script` is deprecated", category=DeprecationWarning)
        from torch._decomp import decompositions_for_jvp  # noqa: F401


def _t(a: NDArray[np.float64]) -> torch.Tensor:
    return torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float64)


def _fused_layers(model: PhysicalModel) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
    r"""Layers ``[(W, b), ...]`` of an ARX network with the normalisation folded in (physical units).

    First layer: :math:`W_1' = W_1 \operatorname{diag}(1/s_z)`, :math:`b_1' = b_1 - W_1' o_z`; last layer:
    :math:`W_L' = \operatorname{diag}(s_y) W_L`, :math:`b_L' = s_y b_L + (1 - m) o_y` with the
    ``predict_delta`` mask ``m``. Between layers: ``tanh``. Output: ``m y[t] + f(z)``.
    """
    net = model.net
    if not isinstance(net, ARXNet):
        raise SurrogateError("model: expected a linear or mlp surrogate")
    tensors = list(model.parameters()) + list(model.buffers())
    key = tuple((t.data_ptr(), t._version, t.dtype) for t in tensors)
    cached = getattr(model, "_fused_cache", None)
    if cached is not None and cached[0] == key:
        return cached[1], cached[2]
    p, q, r = net.p, net.q, net.r
    sc_z = torch.cat([model.y_scale.repeat(p), model.u_scale.repeat(q), model.d_scale.repeat(r)])
    off_z = torch.cat([model.y_offset.repeat(p), model.u_offset.repeat(q), model.d_offset.repeat(r)])
    linears = [mod for mod in net.net.modules() if isinstance(mod, torch.nn.Linear)]
    layers: list[tuple[torch.Tensor, torch.Tensor]] = [(lin.weight, lin.bias) for lin in linears]
    W, b = layers[0]
    W = W / sc_z
    layers[0] = (W, b - W @ off_z)
    W, b = layers[-1]
    mask = net.delta_mask.to(W.dtype)
    b = model.y_scale * b + (1.0 - mask) * model.y_offset
    layers[-1] = (model.y_scale[:, None] * W, b)
    # valid while no weight or buffer changes (version counters); torch's stub types Module.__setattr__'s
    # value as Tensor | Module, though a Module takes any plain attribute
    model._fused_cache = (key, layers, mask)  # type: ignore[assignment]
    return layers, mask


def _apply(layers: list[tuple[torch.Tensor, torch.Tensor]], a: torch.Tensor, start: int = 0) -> torch.Tensor:
    for W, b in layers[start:]:
        a = torch.nn.functional.linear(torch.tanh(a), W, b)
    return a


def ltv_arx(
    model: PhysicalModel,
    y_past: NDArray[np.float64],
    u_past: NDArray[np.float64],
    d_past: NDArray[np.float64],
    u: NDArray[np.float64],
    d: NDArray[np.float64],
) -> Linearization:
    """LTV-ARX matrices along the rollout (shapes already validated; computed in ``model``'s dtype).

    ``y_past (p, ny)``, ``u_past (q-1, nu)``, ``d_past (r-1, nd)`` chronological; ``u (N, nu)``,
    ``d (N, nd)``. The rollout uses the normalisation-folded layers, with the input and
    disturbance part of the first layer computed for all ``N`` steps in one product; the
    Jacobians come from one ``vmap(jacrev)`` call over the ``N`` windows.
    """
    from qpmpc import ARXModel

    net = model.net
    if not isinstance(net, ARXNet):
        raise SurrogateError("model: expected a linear or mlp surrogate for an LTV-ARX linearisation, "
                             "received an lstm (use prediction_matrix)")
    p, q, r, ny, nu, nd = net.p, net.q, net.r, net.ny, net.nu, net.nd
    N = u.shape[0]
    dtype = model.y_offset.dtype
    def cv(a: ArrayLike) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a), dtype=dtype)

    with torch.no_grad():
        layers, delta = _fused_layers(model)
        W1, b1 = layers[0]
        ky = p * ny
        ku = q * nu
        us = torch.cat([cv(u_past), cv(u)], 0)            # u[-q+1 .. N-1]
        ds = torch.cat([cv(d_past), cv(d)], 0)            # d[-r+1 .. N-1]
        Uw = us.unfold(0, q, 1).transpose(1, 2).flatten(1)  # (N, q nu) chronological windows
        Dw = ds.unfold(0, r, 1).transpose(1, 2).flatten(1)
        pre = torch.addmm(b1, torch.cat([Uw, Dw], 1), W1[:, ky:].T)  # (N, h1)
        Wy = W1[:, :ky]
        ys = list(cv(y_past))
        for t in range(N):
            yw = ys[-1] if p == 1 else torch.cat(ys[len(ys) - p:])
            a = torch.nn.functional.linear(yw, Wy, pre[t])
            y_next = _apply(layers, a, 1) if len(layers) > 1 else a
            ys.append(y_next + delta * ys[-1])
        ybar = torch.stack(ys[p:])
        Yw = torch.stack(ys[:N + p - 1]).unfold(0, p, 1).transpose(1, 2).flatten(1)
        Z = torch.cat([Yw, Uw, Dw], 1)                     # (N, nz)

    def step(z: torch.Tensor) -> torch.Tensor:
        a = torch.nn.functional.linear(z, W1, b1)
        out = _apply(layers, a, 1) if len(layers) > 1 else a
        return out + delta * z[ky - ny:ky]

    J = vmap(jacrev(step))(Z)                              # (N, ny, nz)
    e = ybar - torch.einsum("tij,tj->ti", J, Z)
    Jn = J.double().numpy()
    Jy = Jn[:, :, :ky].reshape(N, ny, p, ny)
    Ju = Jn[:, :, ky:ky + ku].reshape(N, ny, q, nu)
    Jd = Jn[:, :, ky + ku:].reshape(N, ny, r, nd)
    # window position p-1-i is lag i (A[i] multiplies y[t-i])
    A = np.ascontiguousarray(Jy.transpose(0, 2, 1, 3)[:, ::-1])
    B = np.ascontiguousarray(Ju.transpose(0, 2, 1, 3)[:, ::-1])
    C = np.ascontiguousarray(Jd.transpose(0, 2, 1, 3)[:, ::-1])
    return Linearization(y_bar=ybar.double().numpy(), u_bar=np.array(u, dtype=np.float64),
                         model=ARXModel(A, B, C, e.double().numpy()))


def prediction_matrix_from_ltv(lin: Linearization) -> Linearization:
    r"""``G`` from an LTV-ARX linearisation by the recursion (no autograd; numpy).

    .. math::

        G[t, s] = \frac{\partial y[t+1]}{\partial u[s]} = B_{t-s}[t]\,[t-s < q]
                  + \sum_{1 \le i+1 \le \min(p, t-s)} A_i[t]\, G[t-1-i, s]

    Exact for the same model: the chain rule through the rollout, as ``jacrev`` of the rollout
    would compute it, at a fraction of the cost for ARX-type surrogates.
    """
    m = lin.model
    if m is None:
        raise SurrogateError("lin: expected a Linearization with an LTV-ARX model (from ltv_arx)")
    A, B = m.A, m.B
    N, p, ny, _ = A.shape
    q, nu = B.shape[1], B.shape[3]
    G = np.zeros((N, ny, N, nu))
    for t in range(N):
        for s in range(t + 1):
            g = B[t, t - s].copy() if t - s < q else np.zeros((ny, nu))
            for i in range(min(p, t - s)):
                g += A[t, i] @ G[t - 1 - i, :, s]
            G[t, :, s] = g
    return Linearization(y_bar=lin.y_bar, u_bar=lin.u_bar, model=m, G=G.reshape(N * ny, N * nu))


def prediction_matrix(
    model: PhysicalModel,
    y_past: NDArray[np.float64],
    u_past: NDArray[np.float64],
    d_past: NDArray[np.float64],
    u: NDArray[np.float64],
    d: NDArray[np.float64],
    mode: str = "auto",
) -> Linearization:
    """``Ȳ`` and ``G`` of the whole rollout in one ``jacrev``/``jacfwd`` call (any model kind)."""
    N, nu = u.shape
    ny = int(model.y_offset.shape[0])
    dtype = model.y_offset.dtype
    yp, up, dp, ut, dt = (torch.as_tensor(np.ascontiguousarray(a), dtype=dtype) for a in (y_past, u_past, d_past, u, d))

    def f(uflat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y = model.rollout(yp, up, dp, uflat.view(N, nu), dt).reshape(-1)
        return y, y

    if mode == "auto":
        mode = "fwd" if N * nu < N * ny else "rev"
    if mode not in ("fwd", "rev"):
        raise SurrogateError(f"mode: expected 'auto', 'fwd' or 'rev', received {mode!r}")
    if mode == "fwd":
        _load_forward_ad()
    jac = jacfwd(f, has_aux=True) if mode == "fwd" else jacrev(f, has_aux=True)
    G, y = jac(ut.reshape(-1))
    return Linearization(y_bar=y.detach().view(N, ny).double().numpy(), u_bar=np.array(u, dtype=np.float64),
                         G=G.detach().double().numpy())
