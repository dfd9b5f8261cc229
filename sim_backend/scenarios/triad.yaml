# Three AUVs around a static source: the optimum spaces the lines of sight by pi/3.
name: triad
description: 3 AUVs, static source
seed: 1
duration_s: 1800
current_north_mps: 0.02
current_east_mps: -0.03
source:
  model: static
  north_m: 280.0
  east_m: 150.0
vehicles:
  - {id: 1, north_m: 0.0, east_m: 0.0, heading_rad: 0.25, array_bias_rad: "0.7 deg"}
  - {id: 2, north_m: 0.0, east_m: 15.0, heading_rad: 0.25, array_bias_rad: "-0.9 deg"}
  - {id: 3, north_m: 0.0, east_m: 30.0, heading_rad: 0.25, array_bias_rad: "0.5 deg"}
# The truth apart from the vehicles' assumptions, as in claytor-lake: sound speed 1460 m/s
# (they assume 1480), fixed array biases, bearing noise correlated over 3 s, SNR 2 dB below
# the vehicles' objective's law.
acoustics:
  sound_speed_mps: 1460
  noise_correlation_s: 3
comms:
  interval_s: 20
  loss: 0.3
  sound_speed_mps: 1460
vehicle:
  team: [1, 2, 3]
  array:
    snr_ref_db: -8
  mission:
    surface_every_s: 300
    surface_for_s: 30
