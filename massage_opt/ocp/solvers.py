"""The NLP solvers an OCP can use, by name: each entry attaches itself to a CasADi Opti
with the problem's iteration limit and tolerance. The MX graph is expanded to SX (faster:
docs/measurements.md#casadi-and-fatrop).

Each entry also has a warm flavour, for an OCP that is solved again and again from its last
solution (:class:`massage_opt.planner.replan.Replanner`): fatrop's barrier starts at 1e-4
instead of 0.1, IPOPT's start is pushed 1e-5 instead of 1e-3 into its bounds, so a warm
solve does not climb back to where a cold one starts (push: fatrop 12 iterations -> 3,
IPOPT 5-6 -> 2). A cold solve from the IK guess with them can take far longer (the fatrop
beat at 1 Hz: 34 -> 326), so they are not the default."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from massage_opt.errors import UnknownName
from massage_opt.problem import Solver

#: fatrop's least tolerance [-]: it stalls at dual infeasibility ~2e-5 on these problems
#: (no inertia correction of the free tool yaw); 1e-4 converges in a few iterations with
#: every constraint met (the independent check says so).
FATROP_MIN_TOL = 1e-4


def _ipopt(opti: ca.Opti, s: Solver, warm: bool) -> None:
    # start the barrier small and use the given multipliers: a cold start from the IK guess
    # is already close, and a warm start then takes 2-5 iterations instead of climbing back
    # from mu = 0.1 (measured: 37 -> 3)
    options = {"max_iter": s.max_iter, "tol": s.tolerance,
               "acceptable_tol": max(10 * s.tolerance, 1e-5), "print_level": 0, "sb": "yes",
               "mu_strategy": "adaptive", "mu_init": 1e-3,
               "warm_start_init_point": "yes"}  # fmt: skip
    if warm:  # the start pushed less far into the bounds (push: 5-6 iterations -> 2)
        options.update(warm_start_bound_push=1e-5, warm_start_mult_bound_push=1e-5)
    opti.solver("ipopt", {"expand": True, "print_time": False}, options)


def _fatrop(opti: ca.Opti, s: Solver, warm: bool) -> None:
    options = {"max_iter": s.max_iter, "tol": max(s.tolerance, FATROP_MIN_TOL), "print_level": 0}
    if warm:  # fatrop has no warm-start pushes; its barrier starts at 0.1 by default
        options.update(mu_init=1e-4)
    opti.solver("fatrop", {"expand": True, "print_time": False, "structure_detection": "auto",
                           "debug": False, "fatrop": options})  # fmt: skip


#: Solver name -> configuration function ``(opti, problem solver settings, warm) -> None``.
SOLVER_REGISTRY: dict[str, Callable[[ca.Opti, Solver, bool], None]] = {
    "fatrop": _fatrop,
    "ipopt": _ipopt,
}
SOLVERS = tuple(sorted(SOLVER_REGISTRY))


def configure_solver(ocp: Any, solver: str, *, warm: bool = False) -> None:
    """Attach ``solver`` (a :data:`SOLVER_REGISTRY` name) to ``ocp.opti``, its warm flavour
    if ``warm`` (for an OCP solved again from its last solution); record it."""
    try:
        configure = SOLVER_REGISTRY[solver]
    except KeyError:
        raise UnknownName("solver", solver, SOLVERS) from None
    configure(ocp.opti, ocp.problem.solver, warm)
    ocp.solver = solver
    ocp._solver_set = solver


__all__ = ["FATROP_MIN_TOL", "SOLVERS", "SOLVER_REGISTRY", "configure_solver"]
