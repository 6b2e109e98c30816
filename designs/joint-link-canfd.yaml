# The joint design (hil.design.joint, full search, nominal + loaded stage) at the fastest Ts
# the canfd link allows (benches/emulated-canfd.yaml derived by hil.suite.studies.link_study); made with
# hil.suite.studies.link_design, used by `hil suite` when its Ts and delay match.
kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T11:46:05Z'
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
dpf: {tau_s: 0.0008086793650793651, g: 0.08015}
pi: {kp: 0.8002280690243917, ki: 1812.5196951164442, chosen_by: joint, model: discrete}
joint:
  bandwidth_hz: 1058.0290795717403
  evaluations: 77
  seconds: 64.52270178500021
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 237.93355167406818, peak_db: 5.841698729628451, gm_db: 3.5881209736840525,
    pm_deg: 93.03811826240171, rise_s: 0.000923459926820615, settling_s: 0.00447720217659604, overshoot_pct: 1.758491564091491,
    stable: true, spectral_abscissa: -550.6977527962965}
  discrete: {bandwidth_hz: 1058.0290795717403, peak_db: -6.233179013187865e-08, gm_db: 7.0988345222996685,
    pm_deg: 69.1866475381516, rise_s: 0.0003939131185188592, settling_s: 0.0028026352331047928, overshoot_pct: 2.220446049250313e-14,
    stable: true, spectral_abscissa: -1175.4407681807547}
  bench: {file: suite-link-canfd, ts_s: 0.00015873015873015873, dpf_interp_order: 1,
    link_delay_samples: 0, compute_delay_samples: 1}
