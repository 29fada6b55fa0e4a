"""Constants the stages share, in SI units."""

#: The JAKA Zu7 controller's servo period [s]: ``servo_j`` takes one joint command per
#: ``step_num x 8 ms`` (docs/facts.md#zu7-arm). Trajectories are sampled at multiples of it.
SERVO_PERIOD = 0.008

#: Tool speed limit within ``NEAR_BODY_DISTANCE`` of the skin outside the technique [m/s]:
#: the reduced speed of ISO 10218-1:2011 §5.6 (docs/facts.md#safety-limits).
NEAR_BODY_SPEED = 0.25

#: The Robotiq FT 300-S wrist sensor's stream output rate [Hz] (docs/facts.md#ft-300-s-sensor).
FT300_RATE = 100.0

__all__ = ["FT300_RATE", "NEAR_BODY_SPEED", "SERVO_PERIOD"]
