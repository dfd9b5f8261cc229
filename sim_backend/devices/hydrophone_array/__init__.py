"""Twin of ``drivers/hydrophone_array``: the towed array at signal level.

``signal`` holds the pure pieces (baseband synthesis, TWA1 packing, typed faults) used
by tests, benchmarks and the lockstep / stand-alone emulator.
"""
