"""Source estimation: the bearing model, the generalized EKF and the mirror-hypothesis tracker."""
