"""Figures and HTML reports (matplotlib, Agg backend; deterministic PNG metadata)."""
