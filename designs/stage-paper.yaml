# yaml-language-server: $schema=../schemas/plant.schema.json
# The paper's piezo-actuated stage, eq. (1): DAC volts -> sensor volts.
# Coefficients in descending powers of s (s in rad/s).
name: stage-paper
source: >-
  Li et al., High-Bandwidth Control of Nanopositioning Stages via an Inner-Loop
  Delayed Position Feedback, eq. (1); identified with MATLAB's System
  Identification Toolbox from a 100 mV band-limited white noise, 0.05 Hz-10 kHz.
description: unloaded stage, first resonance near 1616 Hz (paper IV.D)
units: {input: V, output: V}
num: [592.8, -1.699e+7, 2.556e+11]
den: [1, 6662, 1.089e+8, 3.472e+11]
band_hz: [1, 4000]
sensor_v_per_um: 0.148
