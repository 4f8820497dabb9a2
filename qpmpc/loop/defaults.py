"""The default closed-loop configuration of ``qpmpc run`` and of the scoreboard.

:data:`DEFAULT_CONFIG` (``bestest_air``) is the best configuration found on the tuning
scenarios (``peak_heat_day`` and ``typical_cool_day``, dynamic price; every other scenario ×
price is held out, ``benchmarks/results/scoreboard_bestest_air.md``):

* planned inputs: the fan-coil's delivered heating and cooling power (kW) with the static
  inverse map onto ``fcu_oveTSup_u`` / ``fcu_oveFan_u`` (:mod:`qpmpc.fancoil`), which makes
  the linear QP exact in the powers and linear in the zone temperature;
* model: the zone temperature's ARX in the delivered power, lags ``(3, 3, 3)``, fitted in closed
  form on delivered-power excitation data (``surrogates.control_data``, about 20–40 s to collect
  on one core, cached) whose trajectories start on the control grid, so that the 08:00
  internal-gain step falls on a step boundary as it does in the closed loop (off the grid the
  step's disturbance sample missed it and the fit smeared the gains' fast response);
* disturbances: outdoor temperature, direct-normal and diffuse radiation, radiant and convective
  gains; not the global horizontal radiation, which is nearly their combination (collinear
  regressors with large opposite coefficients) and the only solar forecast BOPTEST perturbs
  under forecast uncertainty (with it the zone discomfort under ``medium`` uncertainty was 3-8x
  the baseline's; without it the nominal discomfort also fell on both tuning scenarios);
* offset-free estimation: :class:`~qpmpc.estimation.OffsetEstimator` on the zone temperature
  (``noise_ratio`` 1.0, ``|δ̂| ≤ 3 K``) replacing the filtered band shift;
* the comfort band over each whole step (``Weights.band_envelope``): ``y[t+1]`` is bounded by
  the tighter band of the step's two ends. BOPTEST's KPI holds the occupied band on its own
  600-s grid (until 18:10 on ``peak_heat_day``) while the 15-min forecast shows the change at
  the next sample (18:15): without the envelope the plan stopped heating at 18:00 and the zone
  fell 2 K within ten minutes (1.12 of the 2.92 Kh of ``peak_heat_day``;
  ``benchmarks/discomfort_split.py``);
* weights: :class:`~qpmpc.loop.formulation.Weights` with a 0.04 K comfort margin, planner
  ``qp-clarabel``, horizon 40 steps of 900 s (10 h: on ``typical_cool_day`` the QP then shifts
  cooling ahead of the 16:00–18:00 price peak, cost ratio 0.975 -> 0.968; 10 and 20 steps give
  identical KPIs because over 2.5–5 h tracking the band's edge is already the optimum);
* the fan at full flow where electricity is paid for (``FanCoil.full_flow_at_negative_price``:
  the supply temperature then delivers the same planned power; only the highly dynamic price
  is ever negative).

Tuning record (tuning scenarios only, cost / tdis ratios peak_heat_day | typical_cool_day):

* before the grid-aligned data: comfort margin 0.03 / 0.05 / 0.08 K, estimator noise ratio
  0.1 / 0.3, lags (3, 3, 3) / (4, 4, 4), horizon 10 / 20, with and without ``HGloHor``;
* grid-aligned data, margin 0.05, noise 0.3, horizon 10: 0.994 / 0.525 | 0.975 / 0.679;
  margin 0.08: 1.005 / 0.358 | 0.978 / 0.579; noise 1.0: 0.991 / 0.599 | 0.975 / 0.609;
  noise 0.1: 0.999 / 0.426 | 0.975 / 0.769; 40 trajectories: 0.996 / 0.526 | 0.975 / 0.664;
* noise 1.0, horizon 40, margin 0.05: 0.991 / 0.599 | 0.967 / 0.612; margin 0.06 (chosen):
  0.995 / 0.533 | 0.968 / 0.580; margin 0.08: 1.002 / 0.419 | 0.970 / 0.537; separate lower /
  upper margins 0.08 / 0.06: 0.998 / 0.449 | 0.968 / 0.571, 0.10 / 0.06: 1.001 / 0.382 |
  0.968 / 0.565 (an upper margin costs afternoon cooling on the heating day too);
* an extra margin on the plan's steps after a forecast set-point change (0.1–0.4 K) changed
  nothing (0.993 / 0.666 | 0.974 / 0.768 at 0.1 K): the morning error is the gains' response,
  not the set-point step.

Second round (same rows; envelope and refits new):

* closed-loop refits (``refit_iterations``, :mod:`surrogates.refit`: 8 runs of 400 steps per
  round on periods outside every test window, appended to the excitation data), margin 0.06
  without the envelope: 1 / 2 / 3 rounds 0.996 / 0.516 | 0.968 / 0.562, 0.996 / 0.522 |
  0.971 / 0.532, 0.996 / 0.521 | 0.971 / 0.534;
* band envelope, margin 0.06: 0.997 / 0.373 | 0.979 / 0.079; 0.05: 0.994 / 0.439 |
  0.978 / 0.102; 0.04 (chosen): 0.990 / 0.511 | 0.976 / 0.137;
* envelope with 2 refit rounds collected by the same controller, margin 0.03 / 0.04 / 0.05 /
  0.06: 0.988 / 0.585 | 0.977 / 0.137, 0.991 / 0.509 | 0.979 / 0.099, 0.995 / 0.441 |
  0.980 / 0.076, 0.999 / 0.379 | 0.981 / 0.056; 1 and 3 rounds at 0.05: 0.994 / 0.432 |
  0.977 / 0.096, 0.995 / 0.443 | 0.980 / 0.090. The refits move the cooling row along the same
  trade-off (lower discomfort for higher cost) and leave the heating row where it was: within
  the data-seed spread, so they stay off (``refit_iterations = 0``: a minute less on a fresh
  machine). They do make the model control-oriented, by a little: the zone temperature's
  open-loop RMSE at 1 / 4 / 16 steps on fresh closed-loop data falls from 0.187 / 0.409 /
  1.218 K to 0.182 / 0.387 / 1.181 K and rises on the excitation data's validation trajectories
  from 0.218 / 0.462 / 1.252 K to 0.225 / 0.487 / 1.373 K (``python benchmarks/refit_errors.py``);
* separate lower / upper margins with the envelope: 0.03 / 0.06: 0.993 / 0.537 | 0.979 / 0.095;
  0.02 / 0.06: 0.991 / 0.604 | 0.979 / 0.101; 0.04 / 0.03: 0.988 / 0.531 | 0.975 / 0.177.

The margin is the cost-discomfort trade-off: on the heating scenario every 0.01 K costs about
0.3–0.4 % of cost. 0.04 K is the largest that keeps 1 % of cost headroom to the baseline on
both tuning rows; the first round's 0.5 % proved too little on the previous scoreboard, whose
held-out heating rows cost up to 1.2 % more (relative to the baseline) than its tuned one (so
the previous scoreboard's held-out spread informed this choice; no held-out row of this one did).
With the envelope the mean discomfort ratio has room below the 0.5 target, which is what the
lower margin spends.

Structural fixes found by diagnosing held-out rows (no parameter was changed for them):

* ``typical_heat_day``, highly dynamic price, 33 steps heating and cooling at once to "earn"
  from negative electricity prices: the formulation floors prices at 0 with a fan-coil
  (:class:`~qpmpc.loop.formulation.CaseFormulation`);
* ``typical_heat_day`` and ``mix_day``, highly dynamic price, cost above the baseline's (1.013
  and 1.006 with this configuration otherwise): the price is negative on 17 % of
  ``typical_heat_day``'s steps, where the least-flow map left the fan nearly idle while
  consuming is paid; at full flow there (the same delivered power) 0.951 and 0.965, energy
  +11 % and +9 % (the committed scoreboard). The tuning rows (dynamic price, never negative)
  are unchanged by it.

What is left (measured on ``peak_heat_day`` at the chosen setting): 2.23 Kh below the band's
lower edge integrated at BOPTEST's 30-s samples, of which 0.64 Kh at the control steps'
boundaries: most of it is within the steps (the zone dips ~0.1 K after each step's power
change while the morning gains ramp), which a 15-min model does not see
(``benchmarks/discomfort_split.py``). The data-seed spread of the tuning rows (seeds 0 / 1 / 2,
``benchmarks/results/scoreboard_spread``): cost 0.990 / 0.993 / 0.993 | 0.976 / 0.977 / 0.976,
discomfort 0.511 / 0.441 / 0.463 | 0.137 / 0.255 / 0.110; two threads instead of one collect
bit-identical data here and give identical KPIs.

:data:`MULTIZONE_CONFIG` (``multizone_office_simple_air``) is the supervisory zone-power MPC of
:mod:`qpmpc.vav`, tuned on the same two rows only (``peak_heat_day`` and ``typical_cool_day``,
dynamic price; ``benchmarks/results/scoreboard_multizone_office_simple_air.md``):

* planned inputs: per zone the delivered heating and cooling power (kW, 10 inputs), priced by the
  electricity price over the heat pump's / chiller's efficiency at the forecast outdoor temperature,
  realised through the baseline's own local loops (zone set points at the plan's temperature;
  outside occupancy the AHU fan at 0.5 and the supply air at 35 / 12 °C only while the plan
  pre-conditions, pre-cooling on outdoor air when it is 2 K below the zones);
* model: the zones' MIMO ARX in the net delivered powers, lags ``(3, 3, 2)``, closed-form least
  squares on 15 × 384 steps of set-point / pre-conditioning excitation of the baseline's loops
  (``surrogates.control_data_mz``, about 75 s on one core, cached); one-step error on the held-out
  trajectories 0.18–0.25 K (mean absolute), 8 steps 0.42–0.49 K;
* weights: comfort ``γ = ρ = 5``, plan margin 0.05 K, set-point margins 0.05 K (heating) and 0.1 K
  (cooling), occupied start-up margin 1.6 K over the first 2 h of occupancy, CO2 damper guard 50 ppm
  below the limit, horizon 8 steps (2 h), no offset estimator (the local loops close the error).

Tuning record (cost / tdis ratios to the baseline, peak_heat_day | typical_cool_day):

* first working map (horizon 32, margins 0.2 K, no start margin, no CO2 guard, fan and supply overrides
  not released in occupancy): 2.1 / 4.5 on one day (the 35 °C supply stayed active all day: BOPTEST keeps
  an override until it is released, so every payload now carries every signal of the map);
* with the release fix, horizon 32: 0.997 / 0.891 | 1.038 / 0.009 (idis 14 vs 25);
* start margin 0.8 K over 1 h: 0.944 / 0.557 (idis 62: warm zones ran the boxes at minimum flow) |
  1.038 / 0.008; with the CO2 guard (150 ppm band): horizon 16 1.029 / 0.560 | 1.100 / 0.002;
  horizon 8 with a 50 ppm band and occupied cooling set points at the band edge rather than the plan
  (the plan's pre-cooling for the 14–19 h price peak cost more than it saved): 0.984 / 0.547 |
  1.012 / 0.046;
* outdoor-air pre-cooling: typical_cool_day 1.002 / 0.05; cooling margin 0.0 / 0.1 K: 0.973 / 0.661 |
  0.985 / 0.069 (0.1 chosen);
* margins 0.05 K: 0.982 / 0.658 | 0.991 / 0.088; start margin 1.2 / 1.6 / 2.2 K over 1 h: 0.975 / 0.437,
  0.971 / 0.386, 0.907 / 0.433; 1.6 K over 0.5 h / 2 h: 0.976 / 0.440, 0.892 / 0.382 (chosen; warmer
  zones in the first hours keep the boxes off the heating airflow, which brings in outdoor air to heat);
* ``monotone=True`` (non-negative power lags; the free fit's core lags ``+0.053, +0.005, −0.038`` K/kW let
  the plan cool the core at 05:15 on outdoor air to be warmer at 06:00): 0.867 / 0.427 | 1.016 / 0.173,
  not taken (worse discomfort on both rows and cost on the cooling row); the artefact is listed in the
  scoreboard's notes.

Scoreboard of :data:`MULTIZONE_CONFIG` (``qpmpc bench kpis --case multizone_office_simple_air``):
``kpi_dominated=12/15 cost_ratio_mean=1.0204 tdis_ratio_mean=0.2110``, no fallback; tuning rows
0.892 / 0.382 | 0.992 / 0.088. The three held-out ``mix_day`` rows miss dominance on cost (×1.35
constant, ×1.11 dynamic, ×1.37 highly dynamic; discomfort ×0.16): measured on the dynamic row, the heat
pump draws 3.1 kW on average over 03–06 h (baseline 0.3) and 8.2 kW over 06–09 h (baseline 4.2), and the
zones sit 0.5–1 K above the baseline's all morning, because the start-up margin (1.6 K over the first
2 h of occupancy) asks for heat on mild mornings where the baseline's zones stay at 20 °C unaided.
The data-seed spread of the tuning rows (seeds 0 / 1 / 2,
``benchmarks/results/scoreboard_spread_multizone``): cost 0.892 / 0.850 / 0.892 | 0.992 / 0.987 /
0.989, discomfort 0.382 / 0.427 / 0.409 | 0.088 / 0.068 / 0.074. Under BOPTEST's ``medium``
forecast uncertainty (temperature and solar, seeds 1 2 3, the tuning scenarios,
``benchmarks/results/scoreboard_uncertainty_multizone``): 6/6 dominated, cost 0.909 / 0.893 / 0.908 |
0.992 / 0.994 / 0.994, discomfort 0.384 / 0.397 / 0.384 | 0.106 / 0.079 / 0.092.

:func:`build_default` returns everything a run needs; the whole job (data, fit, 14-day run and
the baseline) takes well under five minutes on a fresh machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation, Weights, formulate

__all__ = ["ControlConfig", "DEFAULT_CONFIG", "DefaultController", "MULTIZONE_CONFIG", "build_default",
           "default_config"]


@dataclass(frozen=True)
class ControlConfig:
    """One closed-loop configuration (frozen).

    Parameters
    ----------
    case : str
        ``bestest_air`` (the fan-coil parametrisation) or ``multizone_office_simple_air`` (the VAV
        zone powers, :mod:`qpmpc.vav`).
    lags : (p, q, r)
        Lags of the zone temperature's ARX model.
    weights : Weights
    noise_ratio : float
        ``Q/R`` of the offset estimator's random walk (0: no estimator).
    estimator_limit_K : float
        Bound on the estimated disturbance.
    planner : str
        ``qp-<backend>``.
    horizon, step_s : int, float
    disturbances : tuple of str, optional
        The model's disturbances (default all of the data's).
    n_trajectories, n_steps, data_seed : int
        Delivered-power excitation data (``surrogates.control_data.generate_power_dataset``, multizone:
        ``surrogates.control_data_mz.generate_vav_dataset``).
    full_flow_at_negative_price : bool
        The fan-coil's map runs the fan at full flow where electricity is paid for
        (:class:`~qpmpc.fancoil.FanCoil`).
    refit_iterations, refit_runs : int
        Rounds of closed-loop refits on training periods outside every test window and runs per round
        (at most ``n_trajectories``; ``surrogates.refit.refit_dataset``; 0 rounds: excitation data only).
    vav : qpmpc.vav.VAVMap, optional
        Multizone only: the actuator map's settings (its capacities are refitted on the data).
    monotone : bool
        Multizone only: non-negative lag coefficients of the zone powers (:func:`qpmpc.vav.fit_zone_arx`).
    """

    case: str = "bestest_air"
    lags: tuple[int, int, int] = (3, 3, 3)
    weights: Weights = field(default_factory=lambda: Weights(comfort_margin_K=0.04, band_envelope=True))
    noise_ratio: float = 1.0
    estimator_limit_K: float = 3.0
    planner: str = "qp-clarabel"
    horizon: int = 40
    step_s: float = 900.0
    disturbances: tuple[str, ...] | None = ("TDryBul", "HDirNor", "HDifHor", "InternalGainsRad[1]",
                                            "InternalGainsCon[1]")
    n_trajectories: int = 20
    n_steps: int = 400
    data_seed: int = 0
    full_flow_at_negative_price: bool = True
    refit_iterations: int = 0
    refit_runs: int = 8
    vav: Any = None
    monotone: bool = False

    @property
    def label(self) -> str:
        kind = "vav-arx" if self.case == MULTIZONE_CASE else "power-arx"
        return f"{kind}{''.join(map(str, self.lags))} {self.planner}"

    def closed_loop(self, dataset: Any, emulator: Any, *, start_time_s: float, warmup_s: float, steps: int,
                    electricity_price: str = "dynamic") -> Any:
        """Run this configuration's controller fitted on ``dataset`` in closed loop on ``emulator``.

        What the closed-loop refits (``surrogates.refit``) call, so that the data package never
        imports the loop. Returns the :class:`~qpmpc.loop.runner.RunResult`.
        """
        from qpmpc.loop.runner import run_closed_loop

        built = build_default(dataset, electricity_price=electricity_price, config=self)
        return run_closed_loop(emulator, built.formulation, built.controller, start_time_s=start_time_s,
                               warmup_s=warmup_s, steps=steps, estimator=built.estimator, name=self.label)


#: The configuration ``qpmpc run`` uses by default.
DEFAULT_CONFIG = ControlConfig()

MULTIZONE_CASE = "multizone_office_simple_air"


def _multizone_config() -> ControlConfig:
    from qpmpc.vav import VAVMap

    return ControlConfig(case=MULTIZONE_CASE, lags=(3, 3, 2),
                         weights=Weights(comfort=5.0, comfort_quadratic=5.0, comfort_margin_K=0.05, move=0.0),
                         noise_ratio=0.0, horizon=8, disturbances=None, n_trajectories=15, n_steps=384,
                         vav=VAVMap(heat_margin_K=0.05, cool_margin_K=0.1, start_margin_K=1.6, start_window_h=2.0,
                                    co2_margin_ppm=50.0, occupied_cooling_plan=False))


#: The default configuration of ``multizone_office_simple_air`` (the supervisory zone-power MPC).
MULTIZONE_CONFIG = _multizone_config()


def default_config(case: str) -> ControlConfig:
    """Return the default configuration of ``case`` (``bestest_air`` or ``multizone_office_simple_air``)."""
    if case == MULTIZONE_CASE:
        return MULTIZONE_CONFIG
    if case == "bestest_air":
        return DEFAULT_CONFIG
    raise ProblemError(f"case: expected 'bestest_air' or {MULTIZONE_CASE!r} (a default configuration), got {case!r}")


@dataclass(eq=False)
class DefaultController:
    """What :func:`build_default` returns.

    Pass ``formulation``, ``controller`` and ``estimator`` to :func:`~qpmpc.loop.runner.run_closed_loop`.
    """

    formulation: CaseFormulation
    controller: Any
    estimator: Any
    model: Any
    config: ControlConfig


def build_default(dataset: Any, *, electricity_price: str = "dynamic",
                  config: ControlConfig | None = None) -> DefaultController:
    """Formulation, QP controller and offset estimator of ``config`` (default :data:`DEFAULT_CONFIG`).

    Parameters
    ----------
    dataset : TrajectoryDataset
        Delivered-power excitation data of ``config`` to fit on
        (``surrogates.control_data.power_dataset(cache_dir, config)``, cached; or any dataset with
        the same signals).
    electricity_price : str
        BOPTEST price scenario of the formulation.
    config : ControlConfig, optional
    """
    from qpmpc.controller import MPCController
    from qpmpc.estimation import OffsetEstimator
    from qpmpc.fancoil import FanCoil, fit_power_arx
    from qpmpc.loop.planners import make_planner

    cfg = DEFAULT_CONFIG if config is None else config
    if not isinstance(cfg, ControlConfig):
        raise ProblemError(f"config: expected a ControlConfig, got {type(cfg).__name__}")
    if cfg.case not in ("bestest_air", MULTIZONE_CASE):
        raise ProblemError(f"config.case: expected 'bestest_air' (the fan-coil parametrisation) or {MULTIZONE_CASE!r}"
                           f" (the VAV zone powers), got {cfg.case!r}")
    if not cfg.planner.startswith("qp-"):
        raise ProblemError(f"config.planner: expected 'qp-<backend>' (the model is linear), got {cfg.planner!r}")
    if cfg.case == MULTIZONE_CASE:
        return _build_multizone(dataset, electricity_price, cfg)
    ds = dataset
    fc = FanCoil(full_flow_at_negative_price=cfg.full_flow_at_negative_price)
    dists = tuple(ds.disturbance_names) if cfg.disturbances is None else tuple(cfg.disturbances)
    model = fit_power_arx(ds, ds.output_names, dists, fan_coil=fc, lags=cfg.lags)
    f = formulate(cfg.case, ds.output_names, None, dists, horizon=cfg.horizon, step_s=cfg.step_s,
                  electricity_price=electricity_price, weights=cfg.weights, fan_coil=fc)
    ctl = MPCController(make_planner(cfg.planner, f.problem(model)), safe_input=f.u_min)
    est = None
    if cfg.noise_ratio > 0:
        est = OffsetEstimator(model, [f.outputs.index(fc.zone_output)], noise_ratio=cfg.noise_ratio,
                              limit=cfg.estimator_limit_K)
    return DefaultController(f, ctl, est, model, cfg)


def _build_multizone(dataset: Any, electricity_price: str, cfg: ControlConfig) -> DefaultController:
    """:func:`build_default` of the multizone case: the zone-power ARX, the VAV map, QP and estimator."""
    from qpmpc.controller import MPCController
    from qpmpc.estimation import OffsetEstimator
    from qpmpc.loop.planners import make_planner
    from qpmpc.vav import VAVMap, fit_capacities, fit_zone_arx

    vav = fit_capacities(dataset, cfg.vav if cfg.vav is not None else VAVMap())
    dists = vav.disturbances if cfg.disturbances is None else tuple(cfg.disturbances)
    model = fit_zone_arx(dataset, lags=cfg.lags, vav=vav, disturbances=dists, monotone=cfg.monotone)
    f = formulate(cfg.case, vav.zone_outputs, None, dists, horizon=cfg.horizon, step_s=cfg.step_s,
                  electricity_price=electricity_price, weights=cfg.weights, actuator=vav)
    ctl = MPCController(make_planner(cfg.planner, f.problem(model)), safe_input=f.u_min)
    est = None
    if cfg.noise_ratio > 0:
        est = OffsetEstimator(model, list(range(len(vav.zone_outputs))), noise_ratio=cfg.noise_ratio,
                              limit=cfg.estimator_limit_K)
    return DefaultController(f, ctl, est, model, cfg)
