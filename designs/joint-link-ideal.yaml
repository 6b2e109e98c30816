kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:23:52Z'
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
dpf: {tau_s: 0.000262984314332119, g: 0.18419036383706122}
pi: {kp: 0.4430574220653709, ki: 3373.2615931349396, chosen_by: joint, model: discrete}
joint:
  ratio: 0.5679557980927146
  evaluations: 1681
  seconds: 1.826233701000092
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 1001.4747072183358, flat_band_hz: 610.2174528436163, peak_db: 0.03683685811992173,
    gm_db: 7.943873839946962, pm_deg: 60.921408438896336, rise_s: 0.0003427036697124098, settling_s: 0.001513298279157092,
    overshoot_pct: 3.6576310535555434, stable: true, spectral_abscissa: -2135.068643042045}
  discrete: {bandwidth_hz: 983.3341209702143, flat_band_hz: 725.8562303281549, peak_db: 0.38747392964596533,
    gm_db: 8.06587216758925, pm_deg: 57.133939817836946, rise_s: 0.0003372030125232071, settling_s: 0.0014726584326173796,
    overshoot_pct: 7.764499164647609, stable: true, spectral_abscissa: -2424.0380669424794}
  bench: {file: link study on benches/emulated.yaml, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 0}
