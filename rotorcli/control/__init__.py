"""Controllers for the internal-stator magnetic bearings (thesis Chapter 7).

``weights`` (weighting functions, YAML; weights derived from the plant), ``pd`` (Table 7.1;
gains derived from the plant), ``hinf`` (controller 2: augmented plant, well-posedness, gamma
bisection, freqsep, eq. 7.13; ``SS``, the thin adapter of ``control.StateSpace``), ``verify``
(plant models, full-order verification, loop curves), ``interop`` (python-control objects
and THE sign convention, u = +K y), ``export`` (json / mat / C99 / second-order sections,
balanced truncation). The stages are :mod:`rotorcli.synth` and ``rotor export``.
"""
