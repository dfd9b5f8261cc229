"""Own-ship navigation: where the vehicle is, and how sure it is (published on ``nav``).

``ekf``: the filter's algebra (state: position, water current, sound speed); ``history``: the
own dead reckoning of the last minute, to place late measurements; ``navigator``: the filter
on the bus (compass and speed through the water, GPS fixes at the surface, OWTT ranges to
teammates and a topside node, gates, counters).
"""
