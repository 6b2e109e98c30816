kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:28:22Z'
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
  tau_s: 9.796845131161794e-05
  g: 0.39556604364434766
  root: {re: -2009.9767144790114, im: 9290.413825655845}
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
pi: {kp: 0.27394008475747367, ki: 3041.4437515202526, gm_db_min: 6.0, pm_deg_min: 45.0, chosen_by: joint,
  model: discrete, peak_db_max: 2.0}
predictions:
  continuous: {bandwidth_hz: 693.9333403988162, flat_band_hz: 500.00811041604413, peak_db: 0.16611457881936437,
    gm_db: 9.091939432028077, pm_deg: 59.79994098183482, rise_s: 0.0004169548893960618, settling_s: 0.001722911510659528,
    overshoot_pct: 6.45908203411274, stable: true, spectral_abscissa: -1852.57436583989}
  discrete: {bandwidth_hz: 740.2385935381852, flat_band_hz: 567.7655899516179, peak_db: 0.4770752507226223,
    gm_db: 9.116756033873187, pm_deg: 56.58284802918267, rise_s: 0.000409203017879177, settling_s: 0.0017477606346066935,
    overshoot_pct: 7.88185305185205, stable: true, spectral_abscissa: -2212.6712446393412, gm_plant_input_db: 7.377855050788349,
    pm_plant_input_deg: 53.38973126302993}
  bench: {file: benches/emulated.yaml, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0, compute_delay_samples: 0}
joint:
  ratio: 0.6533598198480738
  active_constraints: [GM at the plant input 6.00 dB on stage-loaded]
  evaluations: 1681
  seconds: 2.6996168420000686
  e_m_pct:
    stage-paper: {'100': 1.4558377551617263, '250': 3.4600304125859176}
    stage-loaded: {'100': 1.263569445071866, '250': 3.1664254681404103}
  paper_e_m_pct:
    stage-paper: {'100': 2.2282327607783614, '250': 5.5749751916887575}
    stage-loaded: {'100': 1.9343404082215434, '250': 4.846519121811868}
  pi_alone: {kp: 0.2960641259903256, ki: 3057.28989695597, ratio: 0.6701351833115393}
