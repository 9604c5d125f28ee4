"""tracker: full-body pose from depth (thesis ch. 6; chapters 3–5).

Modules: ``skeleton`` (§6.2 model, forward kinematics), ``detect``/``kernels`` (§6.1 body-part
detection, m1 map), ``pf``/``cues``/``resample``/``ik`` (§6.3 partitioned particle filter),
``initpose``, ``runner`` (one session), ``metrics`` (§4.2.4), ``inputs``/``outputs``/``cli``
(``kinlab track``, ``kinlab evaluate``). Import modules directly; this package imports nothing.
"""
