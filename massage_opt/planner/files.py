"""Plan files: :meth:`Plan.to_json <massage_opt.planner.plan.Plan.to_json>` writes them,
:func:`load_plan` reads them back (with the desired-force model rebuilt)."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt.errors import FileFormatError
from massage_opt.ocp import OCPSolution
from massage_opt.ocp.template import CycleForce, TemplateSample
from massage_opt.planner.plan import (
    _SOLUTION_ARRAYS,
    _SOLUTION_SCALARS,
    _TEMPLATE_ARRAYS,
    PLAN_FORMAT,
    PLAN_VERSION,
    Plan,
    PlanInfo,
)
from massage_opt.techniques import force_profile

logger = logging.getLogger(__name__)


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read a plan written by :meth:`Plan.to_json`; :class:`FileFormatError` if malformed."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FileFormatError(p, f"cannot read: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise FileFormatError(p, f"not JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise FileFormatError(p, f"not a plan file (format must be {PLAN_FORMAT!r})")
    if data.get("version") != PLAN_VERSION:
        raise FileFormatError(p, f"plan file version {data.get('version')!r}; this library "
                              f"reads version {PLAN_VERSION} (plan it again)")  # fmt: skip
    try:
        sol, tpl = data["solution"], data["template"]
        fields: dict[str, Any] = {name: sol[name] for name in _SOLUTION_SCALARS}
        fields.update({name: np.asarray(sol[name], dtype=float) for name in _SOLUTION_ARRAYS})
        solution = OCPSolution(
            **fields,
            violations=dict(sol["violations"]),
            template_error=dict(sol["template_error"]),
        )
        template = TemplateSample(**{
            name: np.asarray(tpl[name], dtype=bool if name == "contact" else float)
            for name in _TEMPLATE_ARRAYS
        })  # fmt: skip
        plan = Plan(
            info=PlanInfo.from_dict(data["info"]),
            solution=solution,
            template=template,
            tool_position=np.asarray(data["tool_position"], dtype=float),
            tool_rotation=np.asarray(data["tool_rotation"], dtype=float),
            force=_rebuild_force(data.get("force")),
            joint_names=tuple(data["joint_names"]),
            build_time=float(data["build_time"]),
            total_time=float(data["total_time"]),
            meta=dict(data["meta"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(p, f"missing or malformed field: {exc}") from exc
    n = len(plan.joint_names)
    if plan.q.ndim != 2 or plan.q.shape != (len(plan.t), n) or plan.dq.shape != plan.q.shape:
        raise FileFormatError(p, f"q/dq must have shape ({len(plan.t)}, {n})")
    return plan


def _rebuild_force(info: Any) -> CycleForce | None:
    if not info:
        return None
    try:
        profile = force_profile(info["technique"], info.get("profile_variant"),
                                **info.get("profile_params", {}))  # fmt: skip
        window = tuple(info["window"]) if info.get("window") else None
        return CycleForce(profile, info["period"], info["scale"], window, info["time_scale"],
                          info.get("phase", 0.0), info.get("harmonics"))  # fmt: skip
    except Exception:  # the plan stays usable without its force model
        logger.warning("could not rebuild the force profile of the plan", exc_info=True)
        return None


__all__ = ["load_plan"]
