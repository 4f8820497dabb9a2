"""Save and load trained surrogates without executing code from the file.

The file is a ``torch.save`` of plain containers only (``str``, numbers, lists, dicts and tensors):
``{"format", "version", "config", "signals", "state_dict", "metadata_json"}``, read back with
``torch.load(weights_only=True)``, which refuses anything else (no pickled classes or functions).
Metadata is stored as a JSON string.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from surrogates.errors import SurrogateError
from surrogates.models import Normalizer, PhysicalModel, SurrogateConfig, build_network

__all__ = ["FORMAT", "FORMAT_VERSION", "load", "save"]

FORMAT = "qpmpc-surrogate"
FORMAT_VERSION = 1


def save(model: Any, path: str | os.PathLike[str]) -> Path:
    """Write a fitted :class:`~surrogates.Surrogate` to ``path`` (atomically).

    Examples
    --------
    See :func:`load`.
    """
    from qpmpc._json import jsonable
    from surrogates.surrogate import Surrogate

    if not isinstance(model, Surrogate):
        raise SurrogateError(f"model: expected a Surrogate, received {type(model).__name__}")
    module = model._check_fitted()
    cfg = asdict(model.config)
    cfg["lags"] = list(cfg["lags"])
    if isinstance(cfg["predict_delta"], tuple):
        cfg["predict_delta"] = list(cfg["predict_delta"])
    payload = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "config": cfg,
        "signals": {"outputs": list(model.output_names_), "inputs": list(model.input_names_),
                    "disturbances": list(model.disturbance_names_)},
        "state_dict": {k: v.detach().cpu().clone() for k, v in module.state_dict().items()},
        "normalizer": module.normalizer().to_dict(),
        "metadata_json": json.dumps(jsonable(getattr(model, "metadata_", {}), finite=False)),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load(path: str | os.PathLike[str]) -> Any:
    """Read a surrogate written by :func:`save`; never executes code from the file.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset, load
    >>> ds = TrajectoryDataset(np.ones((2, 6, 1)), np.ones((2, 5, 1)), np.ones((2, 5, 1)),
    ...                        np.zeros((2, 6)), ("train", "val"), ("y",), ("u",), ("d",))
    >>> m = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     m2 = load(m.save(tmp + "/m.pt"))
    >>> m2.output_names_, m2.config.kind
    (('y',), 'linear')
    """
    from surrogates.surrogate import Surrogate

    path = Path(path)
    if not path.is_file():
        raise SurrogateError(f"path: expected an existing surrogate file, received {str(path)!r}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise SurrogateError(
            f"path: {str(path)!r} is not a loadable surrogate file ({type(exc).__name__}: {exc})"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise SurrogateError(
            f"path: expected a {FORMAT!r} file, received {type(payload).__name__} without that format tag"
        )
    if payload.get("version") != FORMAT_VERSION:
        raise SurrogateError(f"version: expected format version {FORMAT_VERSION}, received {payload.get('version')!r}")
    cfg = dict(payload["config"])
    cfg["lags"] = tuple(cfg["lags"])
    if isinstance(cfg.get("predict_delta"), list):
        cfg["predict_delta"] = tuple(cfg["predict_delta"])
    config = SurrogateConfig(**cfg)
    sig = payload["signals"]
    names = (tuple(sig["outputs"]), tuple(sig["inputs"]), tuple(sig["disturbances"]))
    ny, nu, nd = (len(n) for n in names)
    norm = Normalizer.from_dict(payload["normalizer"])
    module = PhysicalModel(build_network(config, ny, nu, nd), norm)
    try:
        state = {k: v for k, v in payload["state_dict"].items() if not k.endswith("delta_mask")}  # derived from config
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise SurrogateError(f"state_dict: weights do not match the stored config ({exc})") from exc
    module.set_normalizer(norm)
    model = Surrogate(config)
    model._set_module(module, names)
    model.metadata_ = json.loads(payload["metadata_json"])
    return model
