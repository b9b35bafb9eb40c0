"""File-writing side of the paper's experiments: metrics.json, PNG figures, MCAP logs.

The numerics live in :mod:`tdacm.experiments`; this package only writes what they return.
"""
