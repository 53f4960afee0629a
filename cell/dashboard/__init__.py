"""``tracecell dashboard``: a live web dashboard of one cell or a fleet of cells.

A plain Zenoh subscriber/querier of the documented keys (docs/zenoh-api.md): :mod:`.fleet` keeps
the latest state of every cell, :mod:`.toolpos` turns ``robot/joints`` into the tool's position on
the work plane, :mod:`.server` serves the pages (``static/``) and their Server-Sent Events.
"""
