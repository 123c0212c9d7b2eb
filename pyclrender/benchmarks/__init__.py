"""Measurements behind ``pyclrender bench ...``: medians of repeated runs, never timed tests."""
