r"""The numpy kernels of linear and MLP surrogates: rollout, LTV-ARX linearisation and VJP.

:class:`ARXKernels` is the part of :class:`surrogates.SurrogatePredictor` that runs an ARX network
(``Linear (Tanh Linear)*`` on the window of lagged outputs, inputs and disturbances) in centered
coordinates with the normalisation scales folded into the weights (see :mod:`surrogates.planning`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from surrogates.errors import SurrogateError
from surrogates.models import ARXNet, PhysicalModel

__all__ = ["ARXKernels", "BlockDiagonal", "block_diagonal"]


class ARXKernels:
    """Rollout, linearisation and VJP of an ARX network (mixed into :class:`~surrogates.SurrogatePredictor`).

    Uses the predictor's state: ``lags``, ``sizes``, ``_np_dtype``, ``_offsets``, the folded layers
    ``_W1, _W1y, _W1y_T, _W1u, _W1x_T, _b1, _rest, _rest_T, _diag, _mask, _off_z`` (``_jac_W1, _jac_rest``: the
    first two in the Jacobian's dtype) and the caches
    ``_window_index, _y_window_index, _last_forward`` (set by ``SurrogatePredictor._refresh``).
    """

    lags: tuple[int, int, int]
    sizes: tuple[int, int, int]
    _np_dtype: Any
    _offsets: tuple[NDArray[np.float64], ...]
    _W1: NDArray[Any]
    _W1y: NDArray[Any]
    _W1y_T: NDArray[Any]
    _W1u: NDArray[Any]
    _W1x_T: NDArray[Any]
    _b1: NDArray[Any]
    _rest: list[tuple[NDArray[Any] | BlockDiagonal, NDArray[Any]]]
    _rest_T: list[NDArray[Any] | BlockDiagonal]
    _jac_W1: NDArray[Any]
    _jac_rest: list[tuple[NDArray[Any] | BlockDiagonal, NDArray[Any]]]
    _diag: tuple[NDArray[np.intp], NDArray[np.intp]]
    _mask: NDArray[Any]
    _off_z: NDArray[np.float64]
    _torch_layers: Any
    _torch_mask: Any
    _window_index: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]]
    _y_window_index: dict[int, NDArray[np.intp]]
    _last_forward: Any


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
        """Roll out in centered coordinates (:meth:`_args`), keeping what the derivatives need.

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
        tanh, dot = np.tanh, np.dot                         # W.dot: a dense layer or a BlockDiagonal one
        for t in range(N):
            a = dot(W1y, Y[t:t + p].reshape(-1))
            a += pre[t]
            for (W, b), Hl in zip(rest, H):
                a = W.dot(tanh(a, out=Hl[t]))
                a += b
            a += mask * Y[t + p - 1]
            Y[t + p] = a
        self._last_forward = (key, (Y, X, H))
        return Y, X, H

    def _rollout_arx_torch(self, yp: torch.Tensor, up: torch.Tensor, dp: torch.Tensor, u: torch.Tensor,
                           d: torch.Tensor) -> torch.Tensor:
        """Roll out the same way in torch (differentiable in ``u``; ``addmv`` keeps the graph small)."""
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

    def _ltv_arx(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any], d: NDArray[Any]) -> Any:
        """LTV-ARX model along the rollout, as :func:`surrogates.linearize.ltv_arx` but analytic in numpy."""
        from qpmpc import ARXModel

        ny, nu, nd = self.sizes
        p, q, r = self.lags
        Y, X, H = self._forward_arx(yp, up, dp, u, d)
        N = u.shape[0]
        rows = N * ny
        rest, W1 = self._jac_rest, self._jac_W1                      # in jacobian_dtype
        if H and H[0].dtype != W1.dtype:
            H = [Hl.astype(W1.dtype) for Hl in H]
        if rest:
            # output side first: M[t] = W_L' D_{L-1}[t] ... stays (N, ny, width)
            M = rest[-1][0] * (1.0 - H[-1] * H[-1])[:, None, :]
            for (W, _), Hl in zip(reversed(rest[:-1]), reversed(H[:-1])):
                M = (M.reshape(rows, -1) @ W).reshape(N, ny, -1)
                M *= (1.0 - Hl * Hl)[:, None, :]
            J = (M.reshape(rows, -1) @ W1).reshape(N, ny, -1)        # (N, ny, nz)
        else:
            J = np.repeat(W1[None], N, 0)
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
                v = rest_T[k].dot(v)
                v *= S[k][t]
            V[t] = v
            lam[t + p - 1] += mask * g
            lam[t:t + p] += dot(W1y_T, V[t]).reshape(p, ny)
        Gw = (V @ self._W1u).reshape(N, q, nu)              # cotangents of the input windows
        gu = np.zeros((N + q - 1, nu), self._np_dtype)      # u[-q+1 .. N-1]
        for j in range(q):
            gu[j:j + N] += Gw[:, j]
        return gu[q - 1:]


def _centered_layers(model: PhysicalModel) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    r"""Float64 layers ``[(W, b), ...]`` of an ARX network for centered coordinates ``x - o_x``.

    First layer :math:`W_1 \operatorname{diag}(1/s_z)`, :math:`b_1`; last layer
    :math:`\operatorname{diag}(s_y) W_L`, :math:`s_y b_L` (both for a single linear layer):
    ``y~[t+1] = m y~[t] + f~(z~)`` with ``y~ = y - o_y``, ``z~ = z - o_z``.
    """
    net = model.net
    if not isinstance(net, ARXNet):
        raise SurrogateError("model: expected a linear or mlp surrogate")
    p, q, r = net.p, net.q, net.r

    def f64(t: torch.Tensor) -> NDArray[np.float64]:
        return t.detach().to(torch.float64).numpy().copy()

    sc_z = np.concatenate((np.tile(f64(model.y_scale), p), np.tile(f64(model.u_scale), q),
                           np.tile(f64(model.d_scale), r)))
    layers = [(f64(m.weight), f64(m.bias)) for m in net.net.modules() if isinstance(m, torch.nn.Linear)]
    W, b = layers[0]
    layers[0] = (W / sc_z, b)
    W, b = layers[-1]
    ys = f64(model.y_scale)
    layers[-1] = (ys[:, None] * W, ys * b)
    return layers


def _check_tanh_chain(model: PhysicalModel) -> None:
    """Check that the network is ``Linear (Tanh Linear)*``.

    The numpy paths (and :func:`surrogates.linearize._fused_layers`) assume that shape.
    """
    net = getattr(model.net, "net", None)
    mods = list(net) if isinstance(net, torch.nn.Sequential) else [net]
    ok = bool(mods) and len(mods) % 2 == 1 and all(
        isinstance(m, torch.nn.Linear if i % 2 == 0 else torch.nn.Tanh) for i, m in enumerate(mods))
    if not ok:
        names = [type(m).__name__ for m in mods]
        raise SurrogateError(f"surrogate: expected a Linear/Tanh chain for a linear or mlp network, received {names}")


class BlockDiagonal:
    r"""A square block-diagonal matrix of ``K`` equal ``(h, h)`` blocks, stored as ``(K, h, h)``.

    The hidden layers of an ensemble of ``K`` MLPs (:func:`surrogates.ensemble`) are block-diagonal;
    a product with the blocks costs ``K h^2`` instead of the dense ``(K h)^2``. Supports what the
    ARX kernels use: ``W.dot(x)`` for a vector ``x (K h,)``, ``M @ W`` for ``M (rows, K h)``, ``W.T``
    and ``W.shape``.
    """

    __array_ufunc__ = None  # ``ndarray @ BlockDiagonal`` defers to __rmatmul__

    def __init__(self, blocks: NDArray[Any]) -> None:
        if blocks.ndim != 3 or blocks.shape[1] != blocks.shape[2]:
            raise SurrogateError(f"blocks: expected an array (K, h, h), received shape {blocks.shape}")
        self.blocks = np.ascontiguousarray(blocks)
        self.K, self.h = int(blocks.shape[0]), int(blocks.shape[1])
        self.shape = (self.K * self.h, self.K * self.h)
        self.dtype = blocks.dtype

    def dot(self, x: NDArray[Any]) -> NDArray[Any]:
        """``W x`` for a vector ``x (K h,)``."""
        return np.matmul(self.blocks, x.reshape(self.K, self.h, 1)).reshape(-1)

    def __rmatmul__(self, M: NDArray[Any]) -> NDArray[Any]:
        """``M W`` for ``M (rows, K h)``: per block ``M[:, k] W_k``."""
        rows = M.shape[0]
        out = np.matmul(M.reshape(rows, self.K, self.h).transpose(1, 0, 2), self.blocks)  # (K, rows, h)
        return out.transpose(1, 0, 2).reshape(rows, self.K * self.h)

    @property
    def T(self) -> BlockDiagonal:  # noqa: N802 - the numpy name
        return BlockDiagonal(self.blocks.transpose(0, 2, 1))

    def toarray(self) -> NDArray[Any]:
        """Return the dense ``(K h, K h)`` matrix."""
        out = np.zeros(self.shape, self.dtype)
        for k in range(self.K):
            out[k * self.h:(k + 1) * self.h, k * self.h:(k + 1) * self.h] = self.blocks[k]
        return out


def block_diagonal(W: NDArray[Any], K: int) -> NDArray[Any] | BlockDiagonal:
    """``W`` as a :class:`BlockDiagonal` of ``K`` equal blocks when it is one exactly, else ``W`` itself."""
    n = W.shape[0]
    if K < 2 or W.ndim != 2 or W.shape[1] != n or n % K:
        return W
    h = n // K
    blocks = np.stack([W[k * h:(k + 1) * h, k * h:(k + 1) * h] for k in range(K)])
    dense = BlockDiagonal(blocks).toarray()
    return BlockDiagonal(blocks) if np.array_equal(dense, W) else W

