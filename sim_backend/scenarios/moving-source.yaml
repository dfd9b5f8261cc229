# The paper's receding-horizon example (Figs. 8-9), simulated: two AUVs estimate a moving
# source for 60 s (RHC on the predicted information), then fly in formation relative to
# it: 20 m apart, the baseline along the source's velocity, moving off at a right angle to
# its path. The source turns between 90 and 120 s, as in the paper's Fig. 9. One packet per
# vehicle per 20 s. The vehicles run at the surface (GPS throughout) and keep the 10 m
# clearance at one sigma: at two sigmas of the copies' uncertainty the clearance would not
# leave room for a 20 m formation. A louder source than claytor-lake's, heard to 500 m, so
# that the team keeps bearings while it moves off.
name: moving-source
description: 2 AUVs, a moving source that turns; RHC estimation for 60 s, then formation
seed: 1
duration_s: 300
source:
  model: constant_velocity
  north_m: 0.0
  east_m: 0.0
  velocity_north_mps: 0.25
  velocity_east_mps: 0.15
  turn_at_s: 100
  turn_rad: 1.2
  turn_duration_s: 20
vehicles:
  - {id: 1, north_m: -120.0, east_m: -110.0, heading_rad: 1.6}
  - {id: 2, north_m: -140.0, east_m: -90.0, heading_rad: 1.6}
acoustics:
  snr_ref_db: -5.0
  detection_range_m: 500.0
comms:
  interval_s: 20
  loss: 0.0
vehicle:
  tracker:
    source_model: constant_velocity
    initial_range_std_m: 40.0
  control:
    law: rhc
    clearance_sigmas: 1.0
    rhc:
      switch: time
      switch_after_s: 60
  mission:
    operating_depth_m: 0.0
