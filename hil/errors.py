"""The bench's exceptions.

Every error the bench raises on bad input derives from :class:`HilError` and
from the builtin that fits it, so callers may catch either. The message names
the file, the key or the frame, and what was expected. The CLI turns a
:class:`HilError` into one line on stderr and its :attr:`HilError.exit_code`.
"""

from __future__ import annotations


class HilError(Exception):
    """Base of every error the bench raises on purpose."""

    #: process exit code the CLI uses for this kind of error
    exit_code: int = 2


class ConfigError(HilError, ValueError):
    """A YAML file (plant, design, bench, experiment) is not what was expected."""


class PlantError(ConfigError):
    """A plant file is malformed or describes an improper transfer function."""


class DesignError(HilError, ValueError):
    """A design cannot be computed or does not meet what was asked."""


class BenchError(ConfigError):
    """A bench file is malformed or names something unknown."""


class LinkError(HilError, RuntimeError):
    """The CAN link cannot be opened, or cannot carry the chosen loop rate."""

    exit_code = 3


class BoxError(HilError, RuntimeError):
    """The ADC/DAC box misbehaves: unreachable, bad frame, lost heartbeat."""

    exit_code = 3


class LogError(HilError, ValueError):
    """An MCAP log is missing, unreadable, or lacks what a metric needs."""
