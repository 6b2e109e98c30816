kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:28:35Z'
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
dpf: {tau_s: 0.00034416884939139804, g: 0.03141573310913063}
pi: {kp: 0.5339771166452493, ki: 1443.6633560438538, chosen_by: joint, model: discrete}
joint:
  ratio: 0.07548556577462014
  evaluations: 1671
  seconds: 1.5489714519999325
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 180.42457454497548, flat_band_hz: 87.69611922122168, peak_db: -1.6497782353595023e-05,
    gm_db: 7.299843116366588, pm_deg: 89.05986857593905, rise_s: 0.0016839445427099058, settling_s: 0.00377296371912533,
    overshoot_pct: 0.0, stable: true, spectral_abscissa: -1003.6226797748791}
  discrete: {bandwidth_hz: 457.72196042881376, flat_band_hz: 381.96100633425704, peak_db: 0.41632871087442047,
    gm_db: 7.651015505554673, pm_deg: 57.8255488153053, rise_s: 0.0007936774979480616, settling_s: 0.002603369830563469,
    overshoot_pct: 9.661327446301904, stable: true, spectral_abscissa: -1239.2401490666325, gm_plant_input_db: 7.495677682987976,
    pm_plant_input_deg: 57.38905692661308}
  bench: {file: link study on benches/emulated-can1m.yaml, ts_s: 0.0003333333333333333, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 1}
