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

:func:`build_default` returns everything a run needs; the whole job (data, fit, 14-day run and
the baseline) takes well under five minutes on a fresh machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation, Weights, formulate

__all__ = ["ControlConfig", "DEFAULT_CONFIG", "DefaultController", "build_default"]


@dataclass(frozen=True)
class ControlConfig:
    """One closed-loop configuration (frozen).

    Parameters
    ----------
    case : str
        Only ``bestest_air`` (the fan-coil parametrisation) so far.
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
        Delivered-power excitation data (``surrogates.control_data.generate_power_dataset``).
    full_flow_at_negative_price : bool
        The fan-coil's map runs the fan at full flow where electricity is paid for
        (:class:`~qpmpc.fancoil.FanCoil`).
    refit_iterations, refit_runs : int
        Rounds of closed-loop refits on training periods outside every test window and runs per round
        (at most ``n_trajectories``; ``surrogates.refit.refit_dataset``; 0 rounds: excitation data only).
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

    @property
    def label(self) -> str:
        return f"power-arx{''.join(map(str, self.lags))} {self.planner}"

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
    if cfg.case != "bestest_air":
        raise ProblemError(f"config.case: expected 'bestest_air' (the fan-coil parametrisation), got {cfg.case!r}")
    if not cfg.planner.startswith("qp-"):
        raise ProblemError(f"config.planner: expected 'qp-<backend>' (the model is linear), got {cfg.planner!r}")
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
