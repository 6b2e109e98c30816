kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-14T16:35:36Z'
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
dpf:
  tau_s: 0.00043011
  g: 0.160445
  root: {re: -1629.1444322759132, im: 10321.299433433693}
  residual: null
  rightmost_confirmed: true
  method:
    name: joint
    plants: [stage-paper, stage-loaded]
    gm_db_min: 6.0
    pm_deg_min: 60.0
    peak_db_max: 1.0
    bench: benches/emulated.yaml
pi: {kp: 0.7190047231481458, ki: 2575.659249906675, gm_db_min: 6.0, pm_deg_min: 60.0, chosen_by: joint,
  model: discrete, peak_db_max: 1.0}
predictions:
  continuous: {bandwidth_hz: 664.2937765441122, peak_db: 0.3272993408215026, gm_db: 6.072226718615806, pm_deg: 79.2467933680735,
    rise_s: 0.00036831782718769416, settling_s: 0.0023776317084720803, overshoot_pct: 0.7039144861376467, stable: true,
    spectral_abscissa: -1071.9690927463894}
  discrete: {bandwidth_hz: 1597.1482731886645, peak_db: -3.40644440234489e-07, gm_db: 6.592843407678302, pm_deg: 75.79564203290751,
    rise_s: 0.00034757788028467464, settling_s: 0.0023796801215747554, overshoot_pct: 0.5184575067631592, stable: true,
    spectral_abscissa: -1156.0187030063876}
  bench: {file: benches/emulated.yaml, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0, compute_delay_samples: 0}
joint:
  bandwidth_hz: 1374.738766178768
  active_constraints: [passband ripple 0.99 dB on stage-paper, GM 6.05 dB on stage-loaded, passband ripple
      0.97 dB on stage-loaded]
  evaluations: 98
  seconds: 15.050121005000165
  baseline_ratio: 1.7954338942690249
