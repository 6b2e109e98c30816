# The joint design (hil.design.joint, full search, nominal + loaded stage) at the fastest Ts
# the can1m link allows (benches/emulated-can1m.yaml derived by hil.suite.studies.link_study); made with
# hil.suite.studies.link_design, used by `hil suite` when its Ts and delay match.
kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T11:48:35Z'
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
dpf: {tau_s: 0.001431171875, g: 0.097552}
pi: {kp: 0.8228035042332005, ki: 1131.1423989231148, chosen_by: joint, model: discrete}
joint:
  bandwidth_hz: 660.4192209211293
  evaluations: 95
  seconds: 149.67525411800034
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 120.11629905079998, peak_db: 6.746623292632097, gm_db: 3.2865987320417718,
    pm_deg: 107.46026026425872, rise_s: 0.0022823934563629225, settling_s: 0.007115871623568511, overshoot_pct: 0.08185129281947923,
    stable: true, spectral_abscissa: -409.97957964909745}
  discrete: {bandwidth_hz: 660.4192209211293, peak_db: -6.14201274747618e-08, gm_db: 6.820609385669403,
    pm_deg: 73.83171600994963, rise_s: 0.0007552109098135505, settling_s: 0.005082621744213088, overshoot_pct: 0.0,
    stable: true, spectral_abscissa: -626.4218862399609}
  bench: {file: suite-link-can1m, ts_s: 0.0003125, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 1}
