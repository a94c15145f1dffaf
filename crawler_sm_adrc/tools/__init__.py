"""Command-line tools: bringup (nodes in one process), SIL runs, demo, tuning, reports."""
