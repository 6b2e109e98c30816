# The default bench: the paper's stage on the emulator, in-process on
# python-can's virtual bus, clocked in lockstep at the paper's 20 kHz.
# The virtual bus stands for no physical link (an ideal link, as the paper's
# dSPACE board was), so the CAN link budget does not limit the loop rate.
name: emulated-paper
description: paper stage (eq. 1) with hysteresis, noise and 16-bit converters; ideal link
ts_s: 5.0e-5
pacing: lockstep
box:
  backend: can
  cycle: compact            # compact: the command doubles as SYNC | canopen: SYNC, command, sample
  node_id: 1
  can: {interface: virtual, channel: hil-bench, fd: false, bitrate_bps: 1000000}
  link: {stands_for: ideal}
  timeout_s: 0.01
  heartbeat_timeout_s: 1.0
  dac: {min_v: 0.0, max_v: 10.0, bits: 16}
  adc: {min_v: 0.0, max_v: 10.0, bits: 16}
emulator:
  run: inprocess            # inprocess (stepped in the caller's thread) | process
  plant: ../designs/stage-paper.yaml
  seed: 1
limits:
  dac_min_v: 0.0
  dac_max_v: 10.0
  safe_v: 0.0
  slew_v_per_s: 2.0e+5
  ramp_v_per_s: 1000.0
  sensor_min_v: -0.5
  sensor_max_v: 10.0
  max_missing_in_row: 5
realtime:
  overrun_policy: warn
  max_overruns_in_row: 10
dpf_interp_order: 1
