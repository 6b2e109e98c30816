kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:28:34Z'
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
dpf: {tau_s: 0.0005480022372893037, g: 7.7955921785084e-05}
pi: {kp: 0.6202646011439907, ki: 2205.795255387075, chosen_by: joint, model: discrete}
joint:
  ratio: 0.15162779447325195
  evaluations: 1667
  seconds: 1.7178037700005007
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 330.25742604386414, flat_band_hz: 161.63491216347944, peak_db: 1.4285011378445107,
    gm_db: 5.452226460737477, pm_deg: 80.45843609675603, rise_s: 0.0008983773732955741, settling_s: 0.003046135653883112,
    overshoot_pct: 1.8875878793129797, stable: true, spectral_abscissa: -800.6659103937822}
  discrete: {bandwidth_hz: 763.2044036755833, flat_band_hz: 601.336912132983, peak_db: 0.5017170896993973,
    gm_db: 7.243225913881543, pm_deg: 56.842681363275716, rise_s: 0.0004227289650970066, settling_s: 0.0017988491643817711,
    overshoot_pct: 9.419458450481933, stable: true, spectral_abscissa: -2393.8817489176913, gm_plant_input_db: 7.243443320730821,
    pm_plant_input_deg: 56.84094766443806}
  bench: {file: link study on benches/emulated-canfd.yaml, ts_s: 0.00016666666666666666, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 1}
