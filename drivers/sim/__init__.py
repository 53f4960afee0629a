"""A simulated JAKA arm: real TCP servers speaking the controller's protocol (tests, demos).

Behaviour where the protocol reference leaves a choice (docs/jaka-tcp-protocol.md):

- Second client on the command port: the newer connection replaces the older one (the older
  socket is closed). Any number of status clients.
- ``servo_j`` beyond the speed limit (``min(model speed, 180 deg/s)`` over ``stepNum`` x cycle):
  ``SimVariant.overspeed`` = ``"error"`` (errorCode "2", default) or ``"drop"`` ("0", target ignored).
- Refusal codes: "-1" servo_j outside servo mode (the real, misspelt message); "2" motion while
  not powered / not enabled / in protective or emergency stop / with a controller error, or a
  target beyond the position limits; "1" unsupported command, bad arguments, ``power_on`` refused,
  ``enable_robot`` while unpowered, ``set_servo_move_filter`` in servo mode. ``shutdown`` is
  never simulated ("1").
- Status packet ``len`` is the packet's exact byte length; ``actual_position``/``position`` are
  zeros unless a ``tcp_pose`` function is given.
- Targets are executed one 8 ms cycle at a time (``servo_j`` over ``stepNum`` cycles,
  ``joint_move`` along a straight joint line), which moves ``joint_actual_position``.

Fault switches (:class:`SimFaults`, read live): drop the connection after N setpoints,
protective stop / emergency stop / controller error at N, reply delay, status stall at N or
at t s, refuse power-on. Variants (:class:`SimVariant`): state flag forms, whole / byte-by-byte /
coalesced reply writes, overspeed handling, error replies without ``cmdName``.
"""

from drivers.sim.model import NOT_IN_SERVO_MSG, RecordedSetpoint
from drivers.sim.options import SimFaults, SimVariant
from drivers.sim.server import SimulatedArm

__all__ = ["NOT_IN_SERVO_MSG", "RecordedSetpoint", "SimFaults", "SimVariant", "SimulatedArm"]
