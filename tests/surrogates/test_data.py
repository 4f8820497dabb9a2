"""Dataset container and random-input generation on the embedded bestest_air emulator."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from surrogates import (
    EmbeddedFactory,
    GenerationConfig,
    SurrogateError,
    TrajectoryDataset,
    generate_dataset,
)

SMALL = dict(
    n_trajectories=4, n_steps=6, step_s=900.0, warmup_s=3600.0, hold_steps=(1, 3), fractions=(0.5, 0.25), seed=3
)


def test_generate_small_dataset(tmp_path):
    cfg = GenerationConfig("bestest_air", **SMALL)
    seen = []
    with ThreadPoolExecutor(2) as ex:
        ds = generate_dataset(cfg, tmp_path, executor=ex, progress=lambda done, tot: seen.append((done, tot)))
    assert ds.y.shape == (4, 7, 4) and ds.u.shape == (4, 6, 2) and ds.d.shape == (4, 6, 8)
    assert ds.extra.shape == (4, 6, 2) and ds.extra_names == ("LowerSetp[1]", "UpperSetp[1]")
    assert sorted(ds.split) == ["test", "train", "train", "val"]
    assert seen[-1] == (4, 4)
    lo = np.array([285.15, 0.0])
    hi = np.array([313.15, 1.0])
    assert (ds.u >= lo).all() and (ds.u <= hi).all()
    np.testing.assert_allclose(np.diff(ds.time_s, axis=1), 900.0)
    # hold times: consecutive equal inputs occur
    assert (np.diff(ds.u, axis=1) == 0).any()
    starts = np.array(ds.metadata["start_s"])
    assert np.all(np.diff(starts) > 0) and starts[-1] - starts[0] > 180 * 86400  # spread over the year
    assert ds.units["zon_reaTRooAir_y"] == "K" and ds.metadata["case"] == "bestest_air"
    ds2 = TrajectoryDataset.load(tmp_path / "dataset.npz")
    np.testing.assert_array_equal(ds2.y, ds.y)
    assert ds2.split == ds.split and ds2.metadata["generation"]["seed"] == 3
    # deterministic given the seed, whatever the executor
    with ThreadPoolExecutor(1) as ex:
        again = generate_dataset(cfg, tmp_path / "again", executor=ex, progress=False)
    np.testing.assert_array_equal(again.u, ds.u)
    np.testing.assert_array_equal(again.y, ds.y)


class _FailingFactory:
    """Emulator factory whose emulator fails on the trajectory starting at ``bad_start``."""

    def __init__(self, bad_start: float) -> None:
        self.bad_start = bad_start
        self.inner = EmbeddedFactory("bestest_air")

    def __call__(self):
        emu = self.inner()
        bad = self.bad_start
        init = emu.initialize

        def initialize(start_time, warmup_period, final_time=None):
            if abs(start_time - bad) < 1:
                raise RuntimeError("simulated crash")
            return init(start_time, warmup_period)

        emu.initialize = initialize
        return emu


def test_resume_after_failure_keeps_finished_and_ignores_partial(tmp_path):
    cfg = GenerationConfig("bestest_air", **SMALL)
    starts = cfg.start_times()
    with ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match="trajectory 2 .* failed: simulated crash.*rerun to resume"):
            generate_dataset(cfg, tmp_path, executor=ex, factory=_FailingFactory(starts[2]), progress=False)
    folder = tmp_path / "trajectories"
    kept = sorted(p.name for p in folder.glob("traj_*.npz"))
    assert "traj_00002.npz" not in kept and len(kept) >= 1
    # a half-written file (killed mid-write) and a stale temporary file
    (folder / "traj_00003.npz").write_bytes(b"PK\x03\x04 truncated")
    (folder / "traj_00001.npz.123.tmp").write_bytes(b"junk")
    mtimes = {p.name: p.stat().st_mtime_ns for p in folder.glob("traj_0000[0].npz")}
    done = []
    with ThreadPoolExecutor(1) as ex:
        ds = generate_dataset(cfg, tmp_path, executor=ex, progress=lambda d, t: done.append(d))
    assert done[0] >= 1  # resumed with finished trajectories counted
    assert {p.name: p.stat().st_mtime_ns for p in folder.glob("traj_0000[0].npz")} == mtimes  # not regenerated
    assert not list(folder.glob("*.tmp"))
    with ThreadPoolExecutor(1) as ex:
        fresh = generate_dataset(cfg, tmp_path / "fresh", executor=ex, progress=False)
    np.testing.assert_array_equal(ds.y, fresh.y)


def test_resume_with_other_config_is_refused(tmp_path):
    cfg = GenerationConfig("bestest_air", **SMALL)
    (tmp_path / "generation.json").write_text(json.dumps({**cfg.resolved(), "seed": 99}))
    with pytest.raises(SurrogateError, match=r"different config \(fields \['seed'\]\)"):
        generate_dataset(cfg, tmp_path, progress=False)
    # a folder from before fixed inputs existed (no such field) resumes as one without them
    old = {k: v for k, v in cfg.resolved().items() if k != "fixed_inputs"}
    (tmp_path / "generation.json").write_text(json.dumps(old))
    assert generate_dataset(cfg, tmp_path, progress=False, max_workers=1).n_trajectories == 4
    fixed = GenerationConfig("bestest_air", **SMALL, fixed_inputs={"con_oveTSetHea_u": 290.0})
    with pytest.raises(SurrogateError, match=r"different config \(fields \['fixed_inputs'\]\)"):
        generate_dataset(fixed, tmp_path, progress=False)


def test_process_pool_default(tmp_path):
    cfg = GenerationConfig("bestest_air", n_trajectories=2, n_steps=3, step_s=900.0, warmup_s=0.0, fractions=(0.5, 0.5))
    ds = generate_dataset(cfg, tmp_path, max_workers=2, progress=False)
    assert ds.y.shape == (2, 4, 4)


def test_bad_generation_inputs():
    with pytest.raises(
        SurrogateError, match=r"outputs: expected measurements of bestest_air, received unknown \['nope_y'\]"
    ):
        GenerationConfig("bestest_air", outputs=("nope_y",)).resolved()
    with pytest.raises(SurrogateError, match=r"inputs: expected inputs"):
        GenerationConfig("bestest_air", inputs=("fcu_oveTSup",)).resolved()
    with pytest.raises(
        SurrogateError, match=r"disturbances: expected distinct names, received \['TDryBul'\] more than once"
    ):
        GenerationConfig("bestest_air", disturbances=("TDryBul", "HGloHor", "TDryBul")).resolved()
    with pytest.raises(SurrogateError, match="case:"):
        GenerationConfig("no_such_case").resolved()
    with pytest.raises(SurrogateError, match="hold_steps"):
        GenerationConfig("bestest_air", hold_steps=(3, 1))
    with pytest.raises(SurrogateError, match="n_steps: expected an integer >= 1"):
        GenerationConfig("bestest_air", n_steps=0)


def test_dataset_validation_and_signal_mismatch(fitted, tiny_ds):
    with pytest.raises(SurrogateError, match=r"u: expected shape \(2, 3, n\)"):
        TrajectoryDataset(np.zeros((2, 4, 1)), np.zeros((2, 4, 1)), np.zeros((2, 3, 0)), np.zeros((2, 4)),
                          ("train", "val"), ("y",), ("u",), ())
    with pytest.raises(SurrogateError, match="split: expected 2 labels"):
        TrajectoryDataset(np.zeros((2, 4, 1)), np.zeros((2, 3, 1)), np.zeros((2, 3, 0)), np.zeros((2, 4)),
                          ("train", "holdout"), ("y",), ("u",), ())
    with pytest.raises(SurrogateError, match="no trajectory labelled"):
        TrajectoryDataset(np.zeros((1, 4, 1)), np.zeros((1, 3, 1)), np.zeros((1, 3, 0)), np.zeros((1, 4)),
                          ("train",), ("y",), ("u",), ()).select("test")
    from surrogates import evaluate

    renamed = TrajectoryDataset(tiny_ds.y, tiny_ds.u, tiny_ds.d, tiny_ds.time_s, tiny_ds.split,
                                ("T", "Q"), tiny_ds.input_names, tiny_ds.disturbance_names)
    with pytest.raises(SurrogateError, match=r"dataset.output_names: expected \['T', 'P'\].*received \['T', 'Q'\]"):
        evaluate(fitted["mlp"], renamed)


def test_dask_executor(tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed not installed (pip install 'dask[distributed]')"
    )
    cfg = GenerationConfig("bestest_air", n_trajectories=2, n_steps=3, step_s=900.0, warmup_s=0.0, fractions=(0.5, 0.5))
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        ds = generate_dataset(cfg, tmp_path, executor=client.get_executor(), progress=False)
    with ThreadPoolExecutor(1) as ex:
        ref = generate_dataset(cfg, tmp_path / "ref", executor=ex, progress=False)
    np.testing.assert_array_equal(ds.y, ref.y)


def test_boptest_service_over_http_with_threads(tmp_path):
    pytest.importorskip("flask", reason="flask not installed (extra: cases)")
    pytest.importorskip("requests", reason="requests not installed (extra: cases)")
    from cases.server import BoptestServer
    from surrogates import ServiceFactory

    cfg = GenerationConfig("bestest_air", n_trajectories=2, n_steps=3, step_s=900.0, warmup_s=0.0, fractions=(0.5, 0.5))
    with BoptestServer(port=0, max_tests=4) as server, ThreadPoolExecutor(2) as ex:
        ds = generate_dataset(
            cfg, tmp_path, executor=ex, factory=ServiceFactory(server.url, "bestest_air"), progress=False
        )
    with ThreadPoolExecutor(1) as ex:
        ref = generate_dataset(cfg, tmp_path / "ref", executor=ex, progress=False)
    np.testing.assert_allclose(ds.y, ref.y, rtol=1e-12)
    np.testing.assert_allclose(ds.d, ref.d, rtol=1e-12)


def test_lockstep_batch_equals_one_by_one_on_multizone(tmp_path):
    from cases.emulators import available_emulators

    if "multizone_office_simple_air" not in available_emulators():
        pytest.skip("no embedded multizone_office_simple_air physics")
    cfg = GenerationConfig("multizone_office_simple_air", n_trajectories=3, n_steps=5, step_s=900.0, warmup_s=3600.0,
                           hold_steps=(1, 2), fractions=(1 / 3, 1 / 3), seed=5)
    with ThreadPoolExecutor(1) as ex:
        one = generate_dataset(cfg, tmp_path / "one", executor=ex, progress=False, batch_size=1)
    with ThreadPoolExecutor(1) as ex:
        seen = []
        batched = generate_dataset(cfg, tmp_path / "batched", executor=ex, batch_size=2,
                                   progress=lambda done, tot: seen.append(done))
    assert seen[-1] == 3
    for key in ("y", "u", "d", "extra", "time_s"):
        np.testing.assert_array_equal(getattr(batched, key), getattr(one, key), err_msg=key)
    assert np.ptp(batched.u, axis=1).max() > 0.1  # the random inputs reached the model
    assert np.abs(np.diff(batched.y, axis=1)).max() > 0.0
    with pytest.raises(SurrogateError, match="batch_size: expected an integer >= 1"):
        generate_dataset(cfg, tmp_path / "bad", batch_size=0, progress=False)


# ------------------------------------------------------------------------ clock disturbances
TOD = ("tod_sin", "tod_cos")


def _assert_same_dataset(a: TrajectoryDataset, b: TrajectoryDataset) -> None:
    for key in ("y", "u", "d", "extra", "time_s"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.disturbance_names == b.disturbance_names and a.units == b.units and a.split == b.split
    assert a.metadata["derived_disturbances"] == b.metadata["derived_disturbances"]


def test_generation_with_the_clock_equals_adding_it_afterwards(tmp_path):
    from cases.specs import get_spec
    from surrogates import with_time_of_day

    base = GenerationConfig("bestest_air", **SMALL)
    with_clock = GenerationConfig("bestest_air", **SMALL, disturbances=get_spec("bestest_air").disturbances + TOD)
    with ThreadPoolExecutor(2) as ex:
        plain = generate_dataset(base, tmp_path / "plain", executor=ex, progress=False)
        clock = generate_dataset(with_clock, tmp_path / "clock", executor=ex, progress=False)
    assert "derived_disturbances" not in plain.metadata and "tod_sin" not in plain.units  # default unchanged
    assert clock.disturbance_names[-2:] == TOD and clock.d.shape == (4, 6, 10)
    assert clock.units["tod_sin"] == clock.units["tod_cos"] == "1"
    assert "sin(2*pi*(t mod 86400)/86400)" in clock.metadata["derived_disturbances"]["tod_sin"]
    phase = 2 * np.pi * (clock.time_s[:, :-1] % 86400.0) / 86400.0  # each step's start time
    np.testing.assert_allclose(clock.d[..., -2], np.sin(phase), atol=1e-15)
    np.testing.assert_allclose(clock.d[..., -1], np.cos(phase), atol=1e-15)
    np.testing.assert_array_equal(clock.d[..., :-2], plain.d)
    _assert_same_dataset(clock, with_time_of_day(plain))
    _assert_same_dataset(TrajectoryDataset.load(tmp_path / "clock" / "dataset.npz"), clock)  # saved with its units
    assert with_time_of_day(clock) is clock  # already there: nothing added
    # a clock signal anywhere in the list, alone with the bounds
    only = GenerationConfig("bestest_air", **SMALL, disturbances=("tod_cos", "TDryBul"))
    with ThreadPoolExecutor(1) as ex:
        mixed = generate_dataset(only, tmp_path / "mixed", executor=ex, progress=False)
    np.testing.assert_array_equal(mixed.d[..., 0], clock.d[..., -1])
    np.testing.assert_array_equal(mixed.d[..., 1], plain.d[..., plain.disturbance_names.index("TDryBul")])


def test_lockstep_batch_with_the_clock_equals_adding_it_afterwards(tmp_path):
    from cases.emulators import available_emulators
    from cases.specs import get_spec
    from surrogates import with_time_of_day

    case = "multizone_office_simple_air"
    if case not in available_emulators():
        pytest.skip("no embedded multizone_office_simple_air physics")
    small = {"n_trajectories": 2, "n_steps": 4, "step_s": 900.0, "warmup_s": 0.0, "fractions": (0.5, 0.5), "seed": 1}
    with ThreadPoolExecutor(1) as ex:
        plain = generate_dataset(GenerationConfig(case, **small), tmp_path / "plain", executor=ex, progress=False,
                                 batch_size=2)
        clock = generate_dataset(GenerationConfig(case, **small, disturbances=get_spec(case).disturbances + TOD),
                                 tmp_path / "clock", executor=ex, progress=False, batch_size=2)
    _assert_same_dataset(clock, with_time_of_day(plain))


def test_clock_names_are_validated():
    with pytest.raises(
        SurrogateError,
        match=r"disturbances: expected forecast points or clock signals "
        r"\['tod_sin', 'tod_cos'\] of bestest_air, received unknown \['tod_tan'\]",
    ):
        GenerationConfig("bestest_air", disturbances=("TDryBul", "tod_tan")).resolved()
    with pytest.raises(SurrogateError, match=r"extra_points: expected forecast points .*unknown \['tod_sin'\]"):
        GenerationConfig("bestest_air", extra_points=("tod_sin",)).resolved()
    from surrogates import with_time_of_day

    ds = TrajectoryDataset(np.zeros((1, 3, 1)), np.zeros((1, 2, 1)), np.zeros((1, 2, 0)), np.zeros((1, 3)),
                           ("train",), ("y",), ("u",), ())
    with pytest.raises(
        SurrogateError, match=r"names: expected clock signals \['tod_sin', 'tod_cos'\], received unknown \['TDryBul'\]"
    ):
        with_time_of_day(ds, ["TDryBul"])
    with pytest.raises(SurrogateError, match="names: expected a sequence of clock signal names"):
        with_time_of_day(ds, "tod_sin")
    with pytest.raises(SurrogateError, match="dataset: expected a TrajectoryDataset"):
        with_time_of_day({"d": 1})
    assert with_time_of_day(ds, ["tod_cos"]).disturbance_names == ("tod_cos",)


def test_a_clock_model_on_a_dataset_without_the_clock_says_how_to_add_it(tiny_ds):
    from surrogates import (
        Surrogate,
        SurrogateConfig,
        TrainConfig,
        evaluate,
        with_time_of_day,
    )

    tod = with_time_of_day(tiny_ds)
    m = Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(tod, TrainConfig(progress=False, closed_form=True))
    with pytest.raises(SurrogateError, match=r"disturbance_names: expected \['TOut', 'tod_sin', 'tod_cos'\].*"
                                             r"received \['TOut'\]; add the clock signals .*with_time_of_day"):
        evaluate(m, tiny_ds, horizon=3)
    assert evaluate(m, tod, horizon=3)["test"] >= 0


def test_a_short_forecast_is_an_error_naming_the_point_not_a_broadcast() -> None:
    from surrogates.data import _forecast_arrays

    start = 900.0 * np.arange(4)
    fc = {"TDryBul": [280.0] * 4, "HGloHor": [0.0]}
    with pytest.raises(
        SurrogateError, match=r"forecast: expected 4 values of each point \(one per step\), received \{'HGloHor': 1\}"
    ):
        _forecast_arrays(fc, ("TDryBul", "HGloHor", "tod_sin"), (), start)
    d, e = _forecast_arrays({"TDryBul": [280.0] * 5}, ("TDryBul", "tod_cos"), (), start)
    assert d.shape == (4, 2) and e.shape == (4, 0)
    np.testing.assert_allclose(d[:, 1], np.cos(2 * np.pi * start / 86400.0))


def test_with_time_of_day_rejects_derived_metadata_that_is_not_a_mapping() -> None:
    from surrogates import with_time_of_day

    ds = TrajectoryDataset(np.zeros((1, 3, 1)), np.zeros((1, 2, 1)), np.zeros((1, 2, 0)), 900.0 * np.arange(3)[None],
                           ("train",), ("y",), ("u",), (), metadata={"derived_disturbances": ["tod_sin"]})
    with pytest.raises(SurrogateError, match=r"dataset.metadata\['derived_disturbances'\]: expected a mapping"):
        with_time_of_day(ds)
    ok = with_time_of_day(TrajectoryDataset(ds.y, ds.u, ds.d, ds.time_s, ds.split, ("y",), ("u",), ()))
    assert ok.disturbance_names == ("tod_sin", "tod_cos")
    assert set(ok.metadata["derived_disturbances"]) == {"tod_sin", "tod_cos"}


# ------------------------------------------------------------------------ constant overrides
def test_fixed_inputs_hold_a_constant_override_on_every_step(tmp_path):
    outs = ("zon_reaTRooAir_y", "fcu_reaFloSup_y")
    cfg = GenerationConfig("bestest_air", **{**SMALL, "n_trajectories": 2, "fractions": (0.5, 0.0)},
                           inputs=("fcu_oveTSup_u",), outputs=outs, fixed_inputs={"fcu_oveFan_u": 0.4})
    free = GenerationConfig("bestest_air", **{**SMALL, "n_trajectories": 2, "fractions": (0.5, 0.0)},
                            inputs=("fcu_oveTSup_u",), outputs=outs)
    with ThreadPoolExecutor(1) as ex:
        ds = generate_dataset(cfg, tmp_path / "fixed", executor=ex, progress=False)
        ref = generate_dataset(free, tmp_path / "free", executor=ex, progress=False)
    flow = ds.y[:, 1:, 1]
    np.testing.assert_allclose(flow, flow[0, 0], rtol=1e-9)  # one fan speed, so one supply flow
    assert np.ptp(ref.y[:, 1:, 1]) > 1e-3 * flow[0, 0]  # the baseline fan moves it
    np.testing.assert_array_equal(ds.u, ref.u)  # the same random draws for the random input
    assert ds.metadata["generation"]["fixed_inputs"] == {"fcu_oveFan_u": 0.4}
    assert TrajectoryDataset.load(tmp_path / "fixed" / "dataset.npz").metadata["generation"]["fixed_inputs"] == \
        {"fcu_oveFan_u": 0.4}


def test_lockstep_batch_with_fixed_inputs_equals_one_by_one_on_multizone(tmp_path):
    from cases.emulators import available_emulators

    if "multizone_office_simple_air" not in available_emulators():
        pytest.skip("no embedded multizone_office_simple_air physics")
    kw = {"n_trajectories": 2, "n_steps": 4, "step_s": 900.0, "warmup_s": 3600.0, "hold_steps": (1, 2),
          "fractions": (0.5, 0.0), "seed": 5}
    cfg = GenerationConfig("multizone_office_simple_air", **kw, fixed_inputs={"hvac_oveAhu_yFan_u": 0.6})
    with ThreadPoolExecutor(1) as ex:
        one = generate_dataset(cfg, tmp_path / "one", executor=ex, progress=False, batch_size=1)
        batched = generate_dataset(cfg, tmp_path / "batched", executor=ex, progress=False, batch_size=2)
        free = generate_dataset(GenerationConfig("multizone_office_simple_air", **kw), tmp_path / "free",
                                executor=ex, progress=False, batch_size=2)
    for key in ("y", "u", "d", "extra", "time_s"):
        np.testing.assert_array_equal(getattr(batched, key), getattr(one, key), err_msg=key)
    fan = list(batched.output_names).index("hvac_reaAhu_PFanSup_y")
    assert np.abs(batched.y[:, 1:, fan] - free.y[:, 1:, fan]).max() > 1.0  # W: the override reached the fan


@pytest.mark.parametrize(("fixed", "match"), [
    ({"fcu_oveFann_u": 0.4}, r"fixed_inputs: expected inputs \(…_u\) of bestest_air, received unknown 'fcu_oveFann_u'"),
    ({"fcu_oveFan_u": 0.4}, r"fixed_inputs: 'fcu_oveFan_u' is also a random input"),
    ({"con_oveTSetHea_u": 400.0}, r"fixed_inputs: expected con_oveTSetHea_u in \[.*\] \(K\), received 400.0"),
    ({"con_oveTSetHea_u": "warm"}, r"fixed_inputs: expected a mapping of input names to numbers"),
    ((("con_oveTSetHea_u", 290.0), ("con_oveTSetHea_u", 291.0)), r"fixed_inputs: expected distinct names"),
])
def test_fixed_inputs_are_validated(fixed, match):
    with pytest.raises(SurrogateError, match=match):
        GenerationConfig("bestest_air", fixed_inputs=fixed).resolved()
