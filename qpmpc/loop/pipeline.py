"""From a planning model to a running controller: the closed loop's seam to the prediction models.

The closed loop never imports :mod:`surrogates`. A model reaches it as a :class:`PlanningModel`
(structural: ``surrogates.pipeline.planning_model`` wraps a trained surrogate as one):

* :func:`formulation_for` — the case's formulation in the model's signal order;
* :func:`build_controller` — the formulation's problem with the model and a planner by benchmark
  name (``qp-osqp``, ``sqp-clarabel``, ``gdm``, …) inside an :class:`~qpmpc.controller.MPCController`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from qpmpc.arx import ARXModel
from qpmpc.controller import MPCController
from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation, Weights, formulate
from qpmpc.loop.planners import make_planner
from qpmpc.options import SolverOptions
from qpmpc.sqp import Linearizable, SQPOptions

__all__ = ["PlanningModel", "build_controller", "formulation_for"]


@runtime_checkable
class PlanningModel(Protocol):
    """A prediction model as the closed loop plans with it.

    ``kind`` is ``"linear"`` when :meth:`arx` is the exact model (a QP planner needs one);
    otherwise :meth:`arx` only gives the lags and sizes (the skeleton of the LTV-ARX models of
    :meth:`predictor`'s linearisations). ``fixed_inputs`` are inputs the model's data held
    constant: the formulation holds them at the same values.
    """

    @property
    def kind(self) -> str: ...
    @property
    def output_names(self) -> tuple[str, ...]: ...
    @property
    def input_names(self) -> tuple[str, ...]: ...
    @property
    def disturbance_names(self) -> tuple[str, ...]: ...
    @property
    def fixed_inputs(self) -> Mapping[str, float]: ...
    def arx(self) -> ARXModel: ...
    def predictor(self) -> Linearizable: ...


def formulation_for(model: PlanningModel, case: str, *, horizon: int = 10, step_s: float = 900.0,
                    electricity_price: str = "constant", weights: Weights | None = None) -> CaseFormulation:
    """Return the case's formulation in the model's signal order, holding its fixed inputs.

    Parameters
    ----------
    model : PlanningModel
        Signal names and fixed inputs of the model.
    case : str
        BOPTEST test case.
    horizon : int
        MPC horizon (control steps).
    step_s : float
        Control step (s).
    electricity_price : str
        BOPTEST price scenario (``constant``, ``dynamic``, ``highly_dynamic``).
    weights : Weights, optional
        Objective weights (default: the formulation's).

    Returns
    -------
    CaseFormulation
    """
    return formulate(case, model.output_names, model.input_names, model.disturbance_names, horizon=horizon,
                     step_s=step_s, electricity_price=electricity_price, weights=weights,
                     fixed_inputs=dict(model.fixed_inputs))


def build_controller(planner: str, formulation: CaseFormulation, model: PlanningModel, *,
                     options: SolverOptions | None = None, sqp: SQPOptions | None = None,
                     baseline_options: Any = None) -> MPCController:
    """Build an :class:`MPCController` running ``planner`` on ``model`` for ``formulation``.

    Parameters
    ----------
    planner : str
        ``qp-<backend>`` needs a linear model (its ARX model gives the QP directly);
        ``sqp-<backend>`` a nonlinear one; ``gdm``/``slsqp`` take either (through the model's
        rollout and gradient, as in the paper).
    formulation : CaseFormulation
        The case's formulation in the model's signal order (:func:`formulation_for`).
    model : PlanningModel
        The prediction model.
    options, sqp, baseline_options
        Backend options, SQP options and GDM/SLSQP options of the planner
        (:func:`~qpmpc.loop.planners.make_planner`).

    Returns
    -------
    MPCController
        Falls back to the input's lower bounds when no plan is available.
    """
    kind = model.kind
    if planner.startswith("qp-"):
        if kind != "linear":
            raise ProblemError(f"planner: {planner!r} solves a linear model's QP; got a {kind!r} surrogate "
                               "(use 'sqp-…')")
        pb = formulation.problem(model.arx())
        solver = make_planner(planner, pb, options=options)
    else:
        pred = model.predictor()
        dense = planner.startswith("sqp-")
        pb = formulation.problem(model.arx(), dense_coefficients=True if dense else None)
        solver = make_planner(planner, pb, formulation.scaled(pred), options=options, sqp=sqp,
                              baseline_options=baseline_options)
    return MPCController(solver, safe_input=formulation.u_min)
