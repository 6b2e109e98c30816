"""Drivers for ADC/DAC boxes: the box interface, the CAN box driver, the stage emulator.

The package stands alone: it imports nothing of :mod:`hil`. Its configuration
is typed (:mod:`drivers.config`, :mod:`drivers.emulator.config`); reading a
bench file into it, finding a backend by name and starting the emulator that a
bench names is the bench's job (:mod:`hil.loop.boxes`).
"""

from drivers.base import Box, BoxInfo, Health, Sample
from drivers.errors import BoxError, DriverConfigError, DriverError, LinkError

__all__ = ["Box", "BoxError", "BoxInfo", "DriverConfigError", "DriverError", "Health",
           "LinkError", "Sample"]
