"""Calibrations a lab makes before the first flight (docs/calibration.md).

Pure numerics over arrays and images already in memory (no files, no bus): ``camera``
(intrinsics from ChArUco or checkerboard views, OpenCV) and ``ft`` (F/T sensor bias and tool
load by linear least squares). The ``tdacm calibrate`` CLI (services/cli/calibrate.py) reads
the inputs and writes the files the services load.
"""
