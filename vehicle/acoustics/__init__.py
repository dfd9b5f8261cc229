"""Host processing of the towed hydrophone array (math.md 7): narrowband analysis
(``spectral``), the usable-signal detector (``detector``), Bartlett / MVDR / MUSIC
beamforming and the bearing variance (``beamformer``), and the block-to-bearing
``pipeline``. Pure numpy/scipy; never imports ``sim_backend``.
"""
