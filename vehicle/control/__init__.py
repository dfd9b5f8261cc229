"""Coordination: the objective J = det U^-1 and the control laws that descend it."""
