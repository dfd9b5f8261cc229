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
  - {id: 1, north_m: 0.0, east_m: 0.0, heading_rad: 0.2}
  - {id: 2, north_m: 0.0, east_m: 15.0, heading_rad: 0.2}
comms:
  interval_s: 20
  loss: 0.3
vehicle:
  mission:
    surface_every_s: 300
    surface_for_s: 30
