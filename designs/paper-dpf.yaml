kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-14T16:44:03Z'
plant:
  name: stage-paper
  source: Li et al., High-Bandwidth Control of Nanopositioning Stages via an Inner-Loop Delayed Position
    Feedback, eq. (1); identified with MATLAB's System Identification Toolbox from a 100 mV band-limited
    white noise, 0.05 Hz-10 kHz.
  units: {input: V, output: V}
  num: [0.0, 592.8, -16990000.0, 255600000000.0]
  den: [1.0, 6662.0, 108900000.0, 347200000000.0]
  band_hz: [1.0, 4000.0]
  sensor_v_per_um: 0.148
  description: unloaded stage, first resonance near 1616 Hz (paper IV.D)
target: {re: -3000.0, im: 9769.9}
dpf:
  tau_s: 0.0002173367118416761
  g: 0.3291156881256813
  root: {re: -3000.000000000001, im: 9769.900000000001}
  residual: 2.033691978340166e-12
  rightmost_confirmed: true
  method:
    name: direct
    equation: 1 = g G(s*) (1 - exp(-s* tau)), Im part solved for tau by Brent
    m: 20
    tolerances: {residual_rad_s: 0.001, brent_xtol_s: 1.0e-22, newton_rtol: 1.0e-14}
    box:
      tau_s: [0.0, 0.0025724665788512007]
      g: [-5.0, 5.0]
    starts: 8
    checked: 1
