"""The stage emulator's physics: plant integrated exactly at Ts, input hysteresis, noise,
converters and amplifier limits, clocked by SYNC (:class:`StageModel`).

The CAN node that speaks the box protocol around it belongs to the drivers package.
"""

from drivers.emulator.config import (
    AmplifierConfig,
    ConverterConfig,
    EmulatorConfig,
    FaultConfig,
    HysteresisConfig,
    NoiseConfig,
    emulator_config,
    emulator_config_from_bench,
)
from drivers.emulator.stage import StageModel, StageStatus

__all__ = [
    "AmplifierConfig",
    "ConverterConfig",
    "EmulatorConfig",
    "FaultConfig",
    "HysteresisConfig",
    "NoiseConfig",
    "StageModel",
    "StageStatus",
    "emulator_config",
    "emulator_config_from_bench",
]
