"""PNG plots of plans (optional: needs matplotlib, the ``plots`` extra)."""
