r"""Ensembles of ARX surrogates, stored exactly as one surrogate of the same kind.

The ensemble of ``K`` one-step maps predicts their mean at every step (the members see the
ensemble's own predictions as lagged outputs during a rollout, like any single model):

.. math::

    y[t+1] = \frac{1}{K} \sum_{k=1}^{K} f_k\big(y[t-p+1..t],\; u[t-q+1..t],\; d[t-r+1..t]\big)

For tanh MLPs with the same number of layers this mean *is* one MLP: the first layers stacked,
the hidden layers block-diagonal, the last layers side by side and divided by ``K`` (widths
add up: two 4 x 256 members make one 4 x 512 network). For linear members it is the mean of
their affine maps. So an ensemble is an ordinary :class:`~surrogates.Surrogate`: it rolls out,
linearises (:meth:`~surrogates.Surrogate.linearize`), plans in qpmpc, saves and loads like one,
at the cost of the wider network. Members must share the kind, lags, layers, ``predict_delta``,
signals and normalisation (fitted on the same training trajectories); LSTMs cannot be merged.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from surrogates.errors import SurrogateError
from surrogates.models import _NORM_FIELDS, ARXNet, PhysicalModel, build_network

__all__ = ["ensemble"]


def _linears(module: PhysicalModel) -> list[torch.nn.Linear]:
    net = module.net
    if not isinstance(net, ARXNet):
        raise SurrogateError(
            "members: expected linear or mlp surrogates, received an lstm (its recurrence cannot be merged)"
        )
    return [m for m in net.net.modules() if isinstance(m, torch.nn.Linear)]


def ensemble(members: Sequence[Any]) -> Any:
    r"""One surrogate whose one-step map is the mean of the members' (see the module docstring).

    Parameters
    ----------
    members : sequence of Surrogate
        At least two fitted linear or MLP surrogates with the same kind, lags, layers,
        ``predict_delta``, signals and normalisation (e.g. seeds trained on one dataset).

    Returns
    -------
    Surrogate
        Kind and lags of the members, ``hidden`` the sum of their widths (MLP), ``metadata_``
        that of the first member plus ``"ensemble"`` (member count, widths, seeds and the
        members' training metadata).

    Examples
    --------
    >>> import numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset, ensemble
    >>> rng = np.random.default_rng(0)
    >>> u = rng.uniform(size=(3, 30, 1)); y = np.zeros((3, 31, 1))
    >>> for t in range(30): y[:, t + 1] = 0.9 * y[:, t] + 0.5 * u[:, t]
    >>> ds = TrajectoryDataset(y, u, np.zeros((3, 30, 0)), np.zeros((3, 31)), ("train", "val", "test"),
    ...                        ("T",), ("fan",), ())
    >>> tc = TrainConfig(epochs=2, progress=False)
    >>> a, b = (Surrogate(SurrogateConfig("mlp", hidden=8, layers=2, seed=s)).fit(ds, tc) for s in (0, 1))
    >>> e = ensemble([a, b])
    >>> e.config.hidden
    16
    >>> args = (y[0, :1], u[0, :0], np.zeros((0, 0)), u[0, :1], np.zeros((1, 0)))
    >>> bool(np.allclose(e.predict(*args), (a.predict(*args) + b.predict(*args)) / 2, atol=1e-6))
    True
    """
    from surrogates.surrogate import Surrogate

    if isinstance(members, Surrogate) or not isinstance(members, Sequence):
        raise SurrogateError(f"members: expected a sequence of fitted Surrogates, received {type(members).__name__}")
    members = list(members)
    if len(members) < 2:
        raise SurrogateError(f"members: expected at least two surrogates, received {len(members)}")
    for i, m in enumerate(members):
        if not isinstance(m, Surrogate):
            raise SurrogateError(f"members[{i}]: expected a Surrogate, received {type(m).__name__}")
        m._check_fitted()
    first = members[0]
    c0 = first.config
    if c0.kind not in ("linear", "mlp"):
        raise SurrogateError(f"members[0].config.kind: expected 'linear' or 'mlp', received {c0.kind!r} "
                             "(an lstm's recurrence cannot be merged)")
    names0 = (first.output_names_, first.input_names_, first.disturbance_names_)
    n0 = first.normalizer_
    for i, m in enumerate(members[1:], start=1):
        c = m.config
        for field in ("kind", "lags", "layers", "predict_delta", "normalization"):
            if getattr(c, field) != getattr(c0, field):
                raise SurrogateError(f"members[{i}].config.{field}: expected {getattr(c0, field)!r} (as members[0]), "
                                     f"received {getattr(c, field)!r}")
        names = (m.output_names_, m.input_names_, m.disturbance_names_)
        for what, got, want in zip(("output_names_", "input_names_", "disturbance_names_"), names, names0):
            if tuple(got) != tuple(want):
                raise SurrogateError(
                    f"members[{i}].{what}: expected {list(want)} (as members[0]), received {list(got)}"
                )
        for k in _NORM_FIELDS:
            if not np.array_equal(getattr(m.normalizer_, k), getattr(n0, k)):
                raise SurrogateError(
                    f"members[{i}].normalizer_.{k}: differs from members[0]'s; ensemble members must be "
                    "fitted on the same training trajectories"
                )
    K = len(members)
    layers = [_linears(m.module_) for m in members]
    ny, nu, nd = first.sizes
    if c0.kind == "linear":
        config = c0
    else:
        config = replace(c0, hidden=sum(m.config.hidden for m in members))
    out = PhysicalModel(build_network(config, ny, nu, nd), n0)
    target = _linears(out)
    with torch.no_grad():
        n = len(target)
        for j, lin in enumerate(target):
            ws: list[torch.Tensor] = [ls[j].weight for ls in layers]
            bs: list[torch.Tensor] = [ls[j].bias for ls in layers]
            if j == n - 1:  # the output layer (the only one of a linear model): the mean
                lin.weight.copy_(torch.cat(ws, dim=1) / K if n > 1 else sum(ws[1:], ws[0]) / K)
                lin.bias.copy_(sum(bs[1:], bs[0]) / K)
            else:  # the members side by side: the first layer stacked, hidden layers block-diagonal
                lin.weight.copy_(torch.cat(ws, dim=0) if j == 0 else torch.block_diag(*ws))
                lin.bias.copy_(torch.cat(bs))
    result = Surrogate(config)
    result._set_module(out, names0)
    meta = copy.deepcopy(dict(getattr(first, "metadata_", {})))
    meta["ensemble"] = {"members": K, "hidden": [int(m.config.hidden) for m in members],
                        "seeds": [int(m.config.seed) for m in members],
                        "member_metadata": [copy.deepcopy(dict(getattr(m, "metadata_", {}))) for m in members]}
    result.metadata_ = meta
    return result
