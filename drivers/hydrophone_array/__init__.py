"""Towed 8-element hydrophone array (TWA1 over Ethernet; ``PROTOCOL.md`` is the spec).

Pure layers, no I/O and no clock: ``protocol`` (data datagrams <-> ``ArrayDatagram``,
the ``ProtocolError`` family), ``control`` (TCP control lines <-> commands and
replies), ``reassembly`` (decoded datagrams -> fixed-length ``AnalysisBlock``s with
gap, duplicate, reorder and clock-jump handling).
"""
