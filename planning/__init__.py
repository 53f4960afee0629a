"""tracecell planning: pure computation from a picture to a validated, timed joint trajectory.

Units everywhere: millimetres, radians, seconds. Planar data lives in the work-plane frame
(x right, y up, mm); spatial data in the robot base frame (mm).
"""
