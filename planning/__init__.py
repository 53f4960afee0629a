"""tracecell planning: pure computation from a picture to a validated, timed joint trajectory.

Units everywhere: millimetres, radians, seconds. Planar data lives in the work-plane frame
(x right, y up, mm); spatial data in the robot base frame (mm).

"The paper", its tables ("Table 4"), figures ("Fig. 11") and steps ("method step 4") cited in
this package are the published method tracecell implements: docs/method.md has a section for
each, and says where tracecell departs from it.
"""
