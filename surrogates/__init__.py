"""PyTorch surrogates of BOPTEST buildings (Linear ARX, MLP, LSTM with lags) for qpmpc.

Data generation from an emulator (:func:`generate_dataset`), training (:meth:`Surrogate.fit`),
multi-step prediction (:meth:`Surrogate.predict`), batched ``torch.func`` linearisation into
``qpmpc.ARXModel`` / prediction matrices (:meth:`Surrogate.linearize`,
:meth:`Surrogate.prediction_matrix`), evaluation (:func:`evaluate`) and persistence
(:func:`save`, :func:`load`); :func:`ensemble` merges members into one surrogate;
:class:`SurrogatePredictor` plugs a fitted surrogate into qpmpc's
SQP, GDM and SLSQP planners. qpmpc receives plain numpy arrays and never imports torch.
"""

from __future__ import annotations

from surrogates.data import (
    DATASET_VERSION,
    EmbeddedFactory,
    GenerationConfig,
    ServiceFactory,
    TrajectoryDataset,
    generate_batch,
    generate_dataset,
    generate_trajectory,
    with_time_of_day,
)
from surrogates.ensemble import ensemble
from surrogates.errors import NotFittedError, SurrogateError
from surrogates.evaluate import (
    evaluate,
    format_table,
    lag_study,
    output_ranges,
    plot_predictions,
    rollout_mse,
)
from surrogates.linearize import Linearization
from surrogates.models import KINDS, Normalizer, SurrogateConfig
from surrogates.persist import load, save
from surrogates.planning import SurrogatePredictor
from surrogates.surrogate import Surrogate
from surrogates.training import History, TrainConfig

__all__ = [
    "DATASET_VERSION",
    "KINDS",
    "EmbeddedFactory",
    "GenerationConfig",
    "History",
    "Linearization",
    "Normalizer",
    "NotFittedError",
    "ServiceFactory",
    "Surrogate",
    "SurrogateConfig",
    "SurrogateError",
    "SurrogatePredictor",
    "TrainConfig",
    "TrajectoryDataset",
    "ensemble",
    "evaluate",
    "format_table",
    "generate_batch",
    "generate_dataset",
    "generate_trajectory",
    "lag_study",
    "load",
    "output_ranges",
    "plot_predictions",
    "rollout_mse",
    "save",
    "with_time_of_day",
]
