"""The simulated implementation of the HAL (lockstep SimClock, in-memory streams), the
world (source, vehicles, ocean acoustics, acoustic channel), one wire-level emulator per
device, and the ground-side commands (sim, scenario, plot, benchmark). May import
anything; nothing in vehicle/, drivers/ or hal/ imports it."""
