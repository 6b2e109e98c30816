kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-14T16:21:09Z'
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
pi:
  kp: 0.3
  ki: 1500.0
  gm_db_min: 6.0
  pm_deg_min: 60.0
  chosen_by: given
  model: continuous
  peak_db_max: 1.0
  gm_db: 11.482152901059452
  pm_deg: 79.02844576433742
  region: {w_c_hz: 1497.9067913464596, gm_w_c_hz: 1497.9067913464596, pm_w_c_hz: 1161.1705199188461}
predictions:
  continuous: {bandwidth_hz: 217.9887008460563, peak_db: -9.247575466289853e-06, gm_db: 11.482152901059452,
    pm_deg: 79.02844576433742, rise_s: 0.0015243908234316675, settling_s: 0.0029909054658837117, overshoot_pct: 2.467446713616539e-06,
    stable: true, spectral_abscissa: -1255.3059337559098}
  discrete: {bandwidth_hz: 248.34398393502602, peak_db: -6.133059904291539e-07, gm_db: 13.035761629045801,
    pm_deg: 74.33003893764985, rise_s: 0.0013993829090276817, settling_s: 0.0025567132541004646, overshoot_pct: 6.115283273100403e-05,
    stable: true, spectral_abscissa: -1598.4536463502666}
  bench: {file: benches/emulated.yaml, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0}
