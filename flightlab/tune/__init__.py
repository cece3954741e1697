"""Gain tuning on the simulator: one objective for every controller, CMA-ES with restarts.

``space``: the free gains of each controller; ``objective``: the closed-loop cost and
constraints of one gain set over a campaign's common random numbers; ``search``: CMA-ES
with restarts and an equal budget per free parameter; ``output``: the gain TOML with its
provenance.
"""
