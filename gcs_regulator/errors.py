"""One error hierarchy for the package.

Every error a user can cause derives from :class:`GcsRegulatorError` *and* the matching
builtin, so library callers can catch ``ValueError``/``TimeoutError`` as usual while the
CLI turns any :class:`GcsRegulatorError` into one line on stderr and exit code 2.
"""

from __future__ import annotations


class GcsRegulatorError(Exception):
    """Base class of every error raised on purpose by gcs_regulator."""


class InputError(GcsRegulatorError, ValueError):
    """Bad user input: a file, a key or a value that cannot be used (exit code 2)."""


class DesignError(GcsRegulatorError, ValueError):
    """A regulator design that cannot be built or would not be stable."""


class LinkError(GcsRegulatorError, RuntimeError):
    """The MAVLink peer refused or misbehaved (mode switch refused, wrong parameter, ...)."""


class LinkTimeout(GcsRegulatorError, TimeoutError):
    """A MAVLink step did not complete within its timeout."""


class LogError(GcsRegulatorError, ValueError):
    """A file that is not a readable MCAP flight log."""
