kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T12:23:54Z'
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
dpf: {tau_s: 0.001492334045118394, g: 0.0016193964386067455}
pi: {kp: 0.6205308423828255, ki: 2200.748595145311, chosen_by: joint, model: discrete}
joint:
  ratio: 0.1515708601978404
  evaluations: 1667
  seconds: 1.031813485999919
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 330.35017760621827, flat_band_hz: 160.95950362801798, peak_db: 1.4250917739360767,
    gm_db: 5.4504356382115615, pm_deg: 80.48201244311271, rise_s: 0.0008987474189409864, settling_s: 0.0030503805617285123,
    overshoot_pct: 1.8371824041312212, stable: true, spectral_abscissa: -799.6154936189754}
  discrete: {bandwidth_hz: 762.8262376242616, flat_band_hz: 598.8600030965581, peak_db: 0.5019926601883286,
    gm_db: 7.249960959426903, pm_deg: 56.83456043883314, rise_s: 0.00042334509406172157, settling_s: 0.0018003773873201982,
    overshoot_pct: 9.341970887735208, stable: true, spectral_abscissa: -2229.7295690073142}
  bench: {file: link study on benches/emulated-canfd.yaml, ts_s: 0.00016666666666666666, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 1}
