"""What the AUV decides: estimation, fusion, team observer, control, mission, comms codec.

Pure logic on a bus. Never imports ``sim_backend`` (a test enforces it).
"""
