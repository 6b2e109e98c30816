kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:23:55Z'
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
dpf: {tau_s: 0.0003295000326398377, g: 0.015434805017003209}
pi: {kp: 0.5364030411668896, ki: 1452.5229970627672, chosen_by: joint, model: discrete}
joint:
  ratio: 0.07511645478983284
  evaluations: 1671
  seconds: 1.0899777790000371
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 181.99724888518907, flat_band_hz: 88.64223837556662, peak_db: -1.612848124155933e-05,
    gm_db: 7.038732768733946, pm_deg: 88.80612030158093, rise_s: 0.0016431011083542905, settling_s: 0.0037653164906006863,
    overshoot_pct: 0.0, stable: true, spectral_abscissa: -950.1195500641564}
  discrete: {bandwidth_hz: 459.5433719957857, flat_band_hz: 381.17951038169616, peak_db: 0.4217736546255101,
    gm_db: 7.657408798223143, pm_deg: 57.626858668391904, rise_s: 0.0007897367374370539, settling_s: 0.002616797751840018,
    overshoot_pct: 9.659165310795025, stable: true, spectral_abscissa: -1221.4038750052296}
  bench: {file: link study on benches/emulated-can1m.yaml, ts_s: 0.0003333333333333333, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 1}
