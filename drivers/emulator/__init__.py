"""The stage emulator's physics: plant integrated exactly at Ts, input hysteresis, noise,
converters and amplifier limits, clocked by SYNC (:class:`StageModel`), and the CAN node
that speaks the box protocol around it (:mod:`drivers.emulator.node`).
"""

from drivers.emulator.config import (
    AmplifierConfig,
    ConverterConfig,
    EmulatorConfig,
    FaultConfig,
    HysteresisConfig,
    NoiseConfig,
    PlantModel,
)
from drivers.emulator.stage import StageModel, StageStatus

__all__ = [
    "AmplifierConfig",
    "ConverterConfig",
    "EmulatorConfig",
    "FaultConfig",
    "HysteresisConfig",
    "NoiseConfig",
    "PlantModel",
    "StageModel",
    "StageStatus",
]
