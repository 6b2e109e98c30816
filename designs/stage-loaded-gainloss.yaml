# The second loaded variant: stage-loaded.yaml (the added mass) with a loss of loop gain,
# G(0) x 0.8135, which brings the -3 dB bandwidth of the paper's gains on the ideal 20 kHz
# bench (no computation delay, the paper's board) to the paper's loaded 552 Hz. Generated
# by hil.design.variants.loaded_plant(plant, variants.LOADED_GAIN_LOSS). The factor is a
# fit to one published number, not a measured property of the stage (docs/review.md).
name: stage-loaded-gainloss
source: Li et al., High-Bandwidth Control of Nanopositioning Stages via an Inner-Loop Delayed Position
  Feedback, eq. (1); identified with MATLAB's System Identification Toolbox from a 100 mV band-limited
  white noise, 0.05 Hz-10 kHz.
units: {input: V, output: V}
num: [0.0, 369.73955916929106, -10596955.314248068, 159422117617.52832]
den: [1.0, 5935.583123423062, 83494534.2751324, 266201123051.66168]
band_hz: [1.0, 4000.0]
sensor_v_per_um: 0.148
description: 'loaded stage with a loss of loop gain (G(0) x 0.8135): reproduces the paper''s loaded 552 Hz'
variant_of: stage-paper
variant: 'resonance natural frequency x0.875619 (1574.36 -> 1378.54 Hz), zeta 0.1574 -> 0.1378 (added
  mass: damping coefficient kept), zeros and other poles kept, G(0) x 0.8135 (loss of loop gain)'
