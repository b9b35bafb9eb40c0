"""The few exception types of tdacm. Raise at the boundary with what was expected and what was got."""


class TdacmError(Exception):
    """Base of every error raised by tdacm and its services."""


class ShapeError(TdacmError, ValueError):
    """An array argument has the wrong shape, e.g. "expected 6 strains, got 4"."""


class StateError(TdacmError, RuntimeError):
    """An operation met the wrong state: an event the core does not know, a step before the
    input it needs (e.g. "no vehicle/state yet")."""


class ConfigError(TdacmError, ValueError):
    """A configuration file or override is invalid: unknown key, wrong type, out of range."""


class DecodeError(TdacmError, ValueError):
    """A wire message could not be decoded: wrong type, truncated, or out of range."""


class NumericalError(TdacmError, ArithmeticError):
    """A numerical routine failed: no convergence, a singular matrix, a non-finite result."""


class CalibrationError(TdacmError, ValueError):
    """The data cannot support a calibration: too few views, a board not found, orientations
    that do not span gravity, degenerate motion. The message says what was expected and got."""
