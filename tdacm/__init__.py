"""tdacm: the pure, deterministic core (no I/O, no clock, no network).

SE(3) geometry, the constant-strain arm + UAV model, camera and line geometry, line extractors,
control laws, metrics and trajectories. Services in ``services/`` adapt it to the bus.
"""

__version__ = "0.1.0"
