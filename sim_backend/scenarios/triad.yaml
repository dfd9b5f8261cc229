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
  - {id: 1, north_m: 0.0, east_m: 0.0, heading_rad: 0.25}
  - {id: 2, north_m: 0.0, east_m: 15.0, heading_rad: 0.25}
  - {id: 3, north_m: 0.0, east_m: 30.0, heading_rad: 0.25}
comms:
  interval_s: 20
  loss: 0.3
vehicle:
  team: [1, 2, 3]
  mission:
    surface_every_s: 300
    surface_for_s: 30
