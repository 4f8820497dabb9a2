"""PyTorch surrogates (Linear/MLP/LSTM with lags): training, rollout, linearisation."""

__all__: list[str] = []
