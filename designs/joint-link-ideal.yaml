# The joint design (hil.design.joint, full search, nominal + loaded stage) at the fastest Ts
# the ideal link allows (benches/emulated.yaml derived by hil.suite.studies.link_study); made with
# hil.suite.studies.link_design, used by `hil suite` when its Ts and delay match.
kind: hil-design
software: {name: piezo-hil, version: 0.1.0}
created_utc: '2026-12-15T11:45:00Z'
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
dpf: {tau_s: 0.0003716875, g: 0.220774}
pi: {kp: 0.6030220456708557, ki: 3068.3872372974524, chosen_by: joint, model: discrete}
joint:
  bandwidth_hz: 1037.8281530916006
  evaluations: 96
  seconds: 87.13935872499997
  plants: [stage-paper, stage-loaded]
  quick: false
predictions:
  continuous: {bandwidth_hz: 1090.1623025320303, peak_db: -1.627517548515172e-06, gm_db: 7.763424717963128,
    pm_deg: 68.61491717683846, rise_s: 0.0003309337639431115, settling_s: 0.0017415648179283185, overshoot_pct: 0.1583404272415212,
    stable: true, spectral_abscissa: -1725.9021272421605}
  discrete: {bandwidth_hz: 1037.8281530916006, peak_db: -1.1081636944808901e-07, gm_db: 8.041500983108033,
    pm_deg: 64.50973876361847, rise_s: 0.00032610908702435397, settling_s: 0.0017611784404466865, overshoot_pct: 2.5178076737436994,
    stable: true, spectral_abscissa: -1731.6171271345088}
  bench: {file: suite-link-ideal, ts_s: 5.0e-05, dpf_interp_order: 1, link_delay_samples: 0,
    compute_delay_samples: 0}
