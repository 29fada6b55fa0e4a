"""Safety: body-region force limits, the planning-time check and the control-loop watchdog.

What is checked, where
----------------------
* **Limits** (:mod:`massage_opt.safety.limits`) -- the one source of the safety limits:
  ISO/TS 15066 force and pressure per region, the tools' contact areas, per-patient
  limits, the margins, the tool speed near the body.
* **Planning time** (:mod:`massage_opt.safety.check`) -- :func:`check_plan` rejects desired
  forces above a region's planning limit and tool speeds near the body above the limit.
* **Each control period, before a command is sent** (:mod:`massage_opt.safety.watchdog`)
  -- :class:`Watchdog` checks force, force rate, the sensor's health, the command, the
  desired force and contact; a trip latches until an explicit restart.
* **After a run** (:mod:`massage_opt.safety.commands`) -- :func:`command_use`: the share
  of the arm's velocity, acceleration and jerk limits the commands used (finite
  differences over the periods); every run log carries it as ``meta["command_use"]``.
* **On a trip** -- the protective stop, :class:`massage_opt.control.stop.ProtectiveStop`
  (stage control, above this one), retracts the tool along the surface normal.

How a control loop uses it (the exact calls)
--------------------------------------------
::

    limits = SafetyLimits.from_scene(scene)                 # once, optionally .tightened()
    check_plan(trajectory, limits, scene, robot)            # before running
    watchdog = Watchdog(limits, robot.limits, period=traj.period,
                        region=traj.meta["region"], tool=traj.meta["tool"])
    stop = None
    for each control period k at time t:
        if stop is None:
            q_cmd = ...                                     # planned q + admittance offset
            events = watchdog.check(SafetyInput(
                t=t, force=f_e, sensor_stamp=stamp, q_command=q_cmd,
                q_previous=q_prev_cmd, contact_expected=f_d > 0, desired_force=f_d,
                region=region_under_tool, sensor_value=raw_sensor_reading))
            if watchdog.tripped:                            # events were logged
                stop = ProtectiveStop(robot, tool_frame, normal_world, q_prev_cmd,
                                      dq=dq_prev_cmd, period=period,
                                      robot_base=scene.robot_base)
        if stop is not None:
            q_cmd = stop.step()                             # retract, then hold
        send(q_cmd); q_prev_cmd = q_cmd

``watchdog.check`` also accepts the fields positionally:
``check(t, force, sensor_stamp, q_command, q_previous, contact_expected)``.
"""

from massage_opt.safety.check import PlanCheck, check_plan
from massage_opt.safety.commands import COMMAND_TOLERANCE, CommandUse, command_use
from massage_opt.safety.limits import (
    ISO_TS_15066_QUASI_STATIC,
    REDUCED_SPEED,
    ROBOT_MOVING_MASS,
    TOOL_CONTACT_AREA,
    IsoRegion,
    RegionLimits,
    SafetyLimits,
    iso_row,
)
from massage_opt.safety.watchdog import (
    CAUSES,
    SENSOR_RANGE,
    TARE_TOLERANCE,
    SafetyEvent,
    SafetyInput,
    Watchdog,
    default_watchdog,
)

__all__ = [
    "CAUSES",
    "COMMAND_TOLERANCE",
    "ISO_TS_15066_QUASI_STATIC",
    "REDUCED_SPEED",
    "ROBOT_MOVING_MASS",
    "SENSOR_RANGE",
    "TARE_TOLERANCE",
    "TOOL_CONTACT_AREA",
    "CommandUse",
    "IsoRegion",
    "PlanCheck",
    "RegionLimits",
    "SafetyEvent",
    "SafetyInput",
    "SafetyLimits",
    "Watchdog",
    "check_plan",
    "command_use",
    "default_watchdog",
    "iso_row",
]
