"""tracecell drivers: stream joint setpoints (radians) to a JAKA arm or to the simulated arm.

Drivers import neither ``planning`` nor ``cell``: they take plain joint arrays (rad), limits as
:class:`drivers.limits.ArmLimits` (numpy arrays, SI units) and a period (s). Degrees exist only
on the wire, in :mod:`drivers.jaka.protocol` (driver) and :mod:`drivers.sim.model` (simulator).

Modules
    base          Driver ABC, RobotState, StreamResult / SendStats / StreamProgress, StopReason
    errors        the exception hierarchy (DriverError and subclasses, robot messages kept)
    limits        ArmLimits (derived from the loaded robot model by cell/robot.py, servo cap applied)
    guard         the pre-send check (position limits, step-implied speed, finiteness)
    framing       incremental decoder of back-to-back JSON objects (driver and simulator)
    clock         absolute-time periodic deadlines
    stop_profile  ruckig deceleration to rest from the commanded motion
    streamer      the send loop (on its own thread) shared by drivers
    realtime      optional SCHED_FIFO for driver threads, locked memory (mlockall)
    stream_process  ProcessDriver: the JAKA driver and its send loop in a stream process of its own
    stream_host   that process (python -m drivers.stream_host): serves one daemon, stops the arm
                  in a controlled way when its daemon dies
    stream_messages  the messages and framing between the two (pipes, non-blocking reports)
    jaka/         JakaDriver: command channel (10001), status channel (10000), start-up, streaming
    sim/          SimulatedArm: the protocol served on real TCP ports, variants and fault switches

Streaming (``Driver.stream``)
    One absolute ``servo_j`` per period on a dedicated thread; deadlines are ``start + k * period``
    (never ``sleep(period)``); replies are read on the channel's reader thread and only counted
    by the send loop. Before each setpoint leaves: finite, inside the position limits, and
    ``|q - q_prev| / period <= min(model speed, 180 deg/s)`` (``q_prev`` is the robot's actual
    position for the first setpoint), checked on the value as rounded for the wire (1e-6 deg).

Stop reasons (``StreamResult.reason``; ``error`` holds the specific exception)
    completed        every setpoint sent and answered "0"
    cancelled        cancel token / ``stop()``: decelerated to rest (ruckig, jerk-limited), checked
    producer_late    an iterator delivered a row after its deadline + late threshold (4 ms):
                     that row is dropped and the arm decelerated to rest (ProducerLateError)
    limit_violation  the pre-send check failed: nothing more is sent (LimitViolationError,
                     ``violation`` gives index, joint, kind, value, limit)
    robot_error      a refused servo_j (RobotCommandError with errorMsg) or a controller
                     error in the status stream (RobotFaultError)
    protective_stop / emergency_stop   status flags, or a refused servo_j that ``get_data``
                     explains (ProtectiveStopError / EmergencyStopError)
    connection_lost  a socket closed or failed, garbage from the robot (ProtocolError), or a
                     servo_j unanswered for ``reply_timeout_s`` (CommandTimeoutError)
    status_silent    no status packet for ``status_timeout_s`` (StatusSilentError)
    After every failure except connection_lost the driver leaves servo mode (best effort).
    ``last_accepted_index`` is the index of the last input setpoint answered "0".
"""
