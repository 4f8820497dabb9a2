from __future__ import annotations

import numpy as np
import pytest
import torch

from surrogates import Surrogate, SurrogateError, load
from tests.surrogates.conftest import history


@pytest.mark.parametrize("kind", ("linear", "mlp", "lstm"))
def test_save_load_round_trip(fitted, tiny_ds, tmp_path, kind):
    m = fitted[kind]
    path = m.save(tmp_path / f"{kind}.pt")
    m2 = Surrogate.load(path)
    assert m2.config == m.config
    assert (m2.output_names_, m2.input_names_, m2.disturbance_names_) == (
        m.output_names_,
        m.input_names_,
        m.disturbance_names_,
    )
    np.testing.assert_array_equal(m2.normalizer_.y_offset, m.normalizer_.y_offset)
    assert m2.normalizer_.kind == m.normalizer_.kind
    h = history(tiny_ds, 0, 5, m.config.lags, 5)
    np.testing.assert_array_equal(m2.predict(*h), m.predict(*h))
    np.testing.assert_array_equal(m2.prediction_matrix(*h).G, m.prediction_matrix(*h).G)
    assert m2.metadata_["train_config"]["epochs"] == m.metadata_["train_config"]["epochs"]
    assert m2.metadata_["history"]["method"] == m.history_.method


class _Evil:
    def __reduce__(self):
        return (print, ("code ran",))


def test_load_never_executes_code(tmp_path, capsys):
    path = tmp_path / "evil.pt"
    torch.save({"format": "qpmpc-surrogate", "obj": _Evil()}, path)
    with pytest.raises(SurrogateError, match="not a loadable surrogate file"):
        load(path)
    assert "code ran" not in capsys.readouterr().out


def test_load_rejects_foreign_and_missing_files(tmp_path):
    p = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, p)
    with pytest.raises(SurrogateError, match="expected a 'qpmpc-surrogate' file"):
        load(p)
    with pytest.raises(SurrogateError, match="expected an existing surrogate file"):
        load(tmp_path / "missing.pt")
    with pytest.raises(SurrogateError, match="expected a Surrogate"):
        from surrogates import save

        save("not a model", tmp_path / "x.pt")  # type: ignore[arg-type]
