# The Claytor Lake field trial (paper, Fig. 5-7), simulated: two AUVs start together,
# run a straight line toward a chase boat carrying the source, switch on the gradient
# controller at their first usable bearing, and end up circling it broadside, pi/2 apart.
name: claytor-lake
description: 2 AUVs, drifting source on a chase boat, straight transit, controller on at the first bearing
seed: 1
duration_s: 1800
current_north_mps: 0.02
current_east_mps: -0.03
source:
  model: drift
  north_m: 300.0
  east_m: 120.0
  drift_radius_m: 15.0
  drift_speed_mps: 0.04
vehicles:
  - {id: 1, north_m: 0.0, east_m: 0.0, heading_rad: 0.2, array_bias_rad: "0.8 deg"}
  - {id: 2, north_m: 0.0, east_m: 15.0, heading_rad: 0.2, array_bias_rad: "-0.6 deg"}
# The lake is not what the vehicles assume (issue 7 item 15): sound speed 1460 m/s against
# the 1480 m/s they range and steer their beamformers with, each array biased by a fixed
# angle, bearing noise correlated over a few seconds, and an SNR 2 dB below the law the
# vehicles' objective expects (vehicle.array.snr_ref_db).
acoustics:
  sound_speed_mps: 1460
  noise_correlation_s: 3
comms:
  interval_s: 20
  loss: 0.3
  sound_speed_mps: 1460
vehicle:
  array:
    snr_ref_db: -8
  mission:
    surface_every_s: 300
    surface_for_s: 30
