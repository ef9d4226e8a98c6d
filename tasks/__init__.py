"""Standardized training tasks (peg transfer, pattern tracing, ...): one module per task.

Empty until the environment-suite issue; the layout is the design card's.
"""
