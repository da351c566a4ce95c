"""Controllers for the internal-stator magnetic bearings (thesis Chapter 7).

``weights`` (weighting functions, YAML; weights derived from the plant), ``pd`` (Table 7.1;
gains derived from the plant), ``hinf`` (controller 2: augmented plant, well-posedness, gamma
bisection in a time-limited child process, freqsep, eq. 7.13), ``ss`` (``SS``, the state
space of every controller and plant, with the lft / feedback / c2d that synthesis needs, in
numpy: python-control is not imported on the synthesis path), ``verify`` (plant models,
full-order verification, loop curves), ``interop`` (python-control objects and THE sign
convention, u = +K y), ``export`` (json / mat / C99 / second-order sections, balanced
truncation). The stages are :mod:`rotorcli.synth` and ``rotor export``.
"""
