kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T11:51:59Z'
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
  tau_s: 0.00015027841910182166
  g: 0.13424654405896183
  root: {re: -1845.3321915200265, im: 9612.143520206866}
  residual: null
  rightmost_confirmed: true
  method:
    name: joint
    plants: [stage-paper, stage-loaded]
    objective: worst e_m(100, 250 Hz) / paper's, over the plants
    gm_db_min: 6.0
    pm_deg_min: 45.0
    peak_db_max: 2.0
    bench: benches/emulated.yaml
pi: {kp: 0.5019237581095464, ki: 3058.4138892442606, gm_db_min: 6.0, pm_deg_min: 45.0, chosen_by: joint,
  model: discrete, peak_db_max: 2.0}
predictions:
  continuous: {bandwidth_hz: 640.0207452863991, flat_band_hz: 377.81970565048624, peak_db: -3.4785446336954044e-07,
    gm_db: 6.938047856816743, pm_deg: 66.57227154938175, rise_s: 0.00037651404433955275, settling_s: 0.0021283908002274463,
    overshoot_pct: 5.960028787102845, stable: true, spectral_abscissa: -1266.1451470904146}
  discrete: {bandwidth_hz: 952.2544813983386, flat_band_hz: 639.8107110025844, peak_db: 0.42474094480413616,
    gm_db: 7.791074159911755, pm_deg: 56.906310691467226, rise_s: 0.0003423598091964358, settling_s: 0.0016676415991480704,
    overshoot_pct: 6.128141039452806, stable: true, spectral_abscissa: -2273.91811664671}
  bench: {file: benches/emulated.yaml, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0}
joint:
  ratio: 0.6523929830720937
  active_constraints: [GM 6.28 dB on stage-loaded]
  evaluations: 1681
  seconds: 7.145062333000169
  e_m_pct:
    stage-paper: {'100': 1.1902745474644982, '250': 2.952378723918303}
    stage-loaded: {'100': 1.2784346777755917, '250': 3.214297882030115}
  paper_e_m_pct:
    stage-paper: {'100': 1.8268583807941108, '250': 4.525605600222226}
    stage-loaded: {'100': 1.9899871153598148, '250': 4.926935091935092}
  pi_alone: {kp: 0.5085919435530419, ki: 3052.0020573137335, ratio: 0.6705247341629669}
