r"""The numpy kernels of LSTM surrogates: rollout, prediction matrix ``G`` and VJP.

:class:`LSTMKernels` is the part of :class:`surrogates.SurrogatePredictor` that runs an LSTM
surrogate (encoder of the past window, cell over the horizon, decoder) in centered coordinates with
the normalisation scales folded into the weights (:class:`_LSTMLayers`, see :mod:`surrogates.planning`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from surrogates.errors import SurrogateError
from surrogates.models import LSTMNet, PhysicalModel

__all__ = ["LSTMKernels"]


#: ``(Y, Hs, Cs, S, Tc, A)`` of :meth:`LSTMKernels._forward_lstm` (``A`` one array per decoder layer)
LSTMForward = tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], list[NDArray[Any]]]


class LSTMKernels:
    """Rollout, ``G`` and VJP of an LSTM network (mixed into :class:`~surrogates.SurrogatePredictor`).

    Uses the predictor's ``sizes``, ``_np_dtype``, ``_lstm`` (:class:`_LSTMLayers`; ``_lstm_jac`` the same in the
    Jacobian's dtype) and the cache
    ``_last_forward`` (set by ``SurrogatePredictor._refresh``).
    """

    sizes: tuple[int, int, int]
    _np_dtype: Any
    _lstm: _LSTMLayers
    _lstm_jac: _LSTMLayers
    _last_forward: Any


    def _forward_lstm(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any],
                      d: NDArray[Any]) -> LSTMForward:
        r"""Roll out the LSTM in numpy (centered coordinates, see :meth:`_args`), keeping what ``G`` needs.

        Returns ``Y (N, ny)`` (centered, ``y - o_y``), the states ``Hs, Cs (N + 1, hs)`` (``h[0], c[0]``
        from the encoder),
        the gate activations ``S (N, 4 hs)`` (:math:`\sigma(i), \sigma(f), \tanh(g), \sigma(o)` of
        every step, :math:`\sigma(x) = (1 + \tanh(x/2))/2`), ``Tc (N, hs)`` = :math:`\tanh c[k+1]`
        and the decoder's tanh activations ``A[l] (N, width)``. The cell runs step by step, the
        input part of the gates and the decoder batched over the horizon. Kept and reused for
        byte-identical inputs, as :meth:`_forward_arx`.
        """
        key = (u.shape[0], b"".join((yp.tobytes(), up.tobytes(), dp.tobytes(), u.tobytes(), d.tobytes())))
        last = self._last_forward
        if last is not None and last[0] == key:
            return last[1]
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
        self._last_forward = (key, out)
        return out

    def _g_lstm(self, yp: NDArray[Any], up: NDArray[Any], dp: NDArray[Any], u: NDArray[Any],
                d: NDArray[Any], split: int | None = None,
                phi_rows: int | None = None) -> tuple[NDArray[Any], NDArray[Any]]:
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
        (rows as row vectors, one product with ``[Φ_c | W_h,o^T]``), and in reverse
        :math:`\bar h = \bar c_{tot} \Phi_c^\top + \bar h' (W_{h,o}^\top \operatorname{diag}(a_o))^\top`.
        ``split`` overrides ``m`` (``0 <= m <= N``); ``split`` and ``phi_rows`` change the cost, not ``G``.
        """
        Y, _, Cs, S, Tc, A = self._forward_lstm(yp, up, dp, u, d)
        L = self._lstm_jac                                           # the layers in jacobian_dtype
        hs, dt = L.hs, L.Wh.dtype
        if S.dtype != dt:
            Cs, S, Tc, A = Cs.astype(dt), S.astype(dt), Tc.astype(dt), [a.astype(dt) for a in A]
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
        phi_rows = _PHI_ROWS if phi_rows is None else phi_rows
        phi = _Phi(L, coef, dt)
        dH = dC = np.zeros((0, hs), dt)
        if m:  # forward: tangent rows s*nu + j of u_j[s], s < m
            dH, dC = _g_forward(L, coef, bc, sf, D, Gout, m, phi, phi_rows)
        if m < N:  # reverse: cotangent rows of dec_k, k = N-1, N-2, ... (block N-1-k), joined at state m
            _g_reverse(L, coef, bc, sf, D, Gout, m, phi, phi_rows, dH, dC)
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
        def f64(t: torch.Tensor) -> NDArray[np.float64]:
            return t.detach().to(torch.float64).numpy().copy()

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
        def cast(a: NDArray[Any]) -> NDArray[Any]:
            return np.ascontiguousarray(a, dtype=dtype)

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
    linears = [m for m in mods[::2] if isinstance(m, torch.nn.Linear)]  # all of them (checked above)
    return [(m.weight.detach().to(torch.float64).numpy().copy(), m.bias.detach().to(torch.float64).numpy().copy())
            for m in linears]


def _lstm_coefficients(S: NDArray[Any], Cs: NDArray[Any],
                       Tc: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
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


class _Phi:
    """Hold ``[Φ_c | W_h,o^T]`` of step ``k`` (forward) or ``[Φ_c | W_h,o^T diag(a_o)]`` (reverse).

    The ``(hs, 2 hs)`` matrix lives in one reused buffer (see :meth:`LSTMKernels._g_lstm`).
    """

    def __init__(self, L: _LSTMLayers, coef: NDArray[Any], dt: Any) -> None:
        hs = L.hs
        self.L, self.coef, self.hs = L, coef, hs
        self.buf = np.empty((hs, 2 * hs), dt)
        self.buf[:, hs:] = L.WhT3[3]

    def __call__(self, k: int, reverse: int) -> NDArray[Any]:
        L, hs, Phi = self.L, self.hs, self.buf
        np.einsum("gab,gb->ab", L.WhT3[:3], self.coef[k, :3], out=Phi[:, :hs])
        if reverse:
            np.multiply(L.WhT3[3], self.coef[k, 3], out=Phi[:, hs:])
        return Phi


def _g_forward(L: _LSTMLayers, coef: NDArray[Any], bc: NDArray[Any], sf: NDArray[Any], D: NDArray[Any],
               Gout: NDArray[Any], m: int, phi: _Phi, phi_rows: int) -> tuple[NDArray[Any], NDArray[Any]]:
    """Propagate forward tangents of ``u[s]``, ``s < m``, through states ``1..m``.

    Write ``Gout[k < m]`` and return ``(dH, dC)``.
    """
    hs, dt = L.hs, Gout.dtype
    nu = L.Wxu.shape[0]
    WhT, Wxu3 = L.WhT, L.Wxu.reshape(nu, 4, hs)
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
    return dH, dC


def _g_reverse(L: _LSTMLayers, coef: NDArray[Any], bc: NDArray[Any], sf: NDArray[Any], D: NDArray[Any],
               Gout: NDArray[Any], m: int, phi: _Phi, phi_rows: int, dH: NDArray[Any], dC: NDArray[Any]) -> None:
    """Reverse cotangents of the outputs ``k >= m`` back to state ``m``, joined with the tangents ``(dH, dC)``."""
    hs, dt = L.hs, Gout.dtype
    N, ny = Gout.shape[0], Gout.shape[1]
    nu = L.Wxu.shape[0]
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
