"""Set-point excitation data of the multizone case (surrogates.control_data_mz)."""

from __future__ import annotations

import numpy as np
import pytest

from surrogates.control_data_mz import generate_vav_dataset, vav_dataset


def test_dataset_holds_delivered_zone_powers():
    from qpmpc.vav import VAVMap

    m = VAVMap()
    ds = generate_vav_dataset(n_trajectories=2, n_steps=12, seed=1, warmup_s=3600.0)
    assert ds.output_names == m.zone_outputs and ds.input_names == m.input_names
    assert ds.disturbance_names == m.disturbances
    u = np.asarray(ds.u)
    assert u.shape == (2, 12, 10) and np.isfinite(u).all() and (u >= 0).all()
    # each zone's power is either heating or cooling, never both
    assert (np.minimum(u[..., :5], u[..., 5:]) == 0).all()
    assert np.asarray(ds.y).shape == (2, 13, 5) and ds.split == ("train", "train")
    with pytest.raises(ValueError, match="n_steps"):
        generate_vav_dataset(n_trajectories=1, n_steps=0)


def test_dataset_is_cached(tmp_path):
    from types import SimpleNamespace

    cfg = SimpleNamespace(n_trajectories=1, n_steps=4, data_seed=2, step_s=900.0)
    a = vav_dataset(tmp_path, cfg)
    assert list(tmp_path.glob("*.npz"))
    b = vav_dataset(tmp_path, cfg)
    assert np.array_equal(np.asarray(a.u), np.asarray(b.u))
