"""tracecell drivers: stream joint setpoints (radians) to a JAKA arm or to the simulated arm.

Drivers import neither ``planning`` nor ``cell``: they take plain joint arrays and a period.
"""
