"""Drivers for ADC/DAC boxes: the box interface, the CAN box driver, the stage emulator."""

from drivers.base import Box, BoxInfo, Health, Sample
from drivers.registry import open_box

__all__ = ["Box", "BoxInfo", "Health", "Sample", "open_box"]
