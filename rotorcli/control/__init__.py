"""Controllers for the internal-stator magnetic bearings (thesis Chapter 7).

``weights`` (weighting functions, YAML), ``pd`` (Table 7.1), ``hinf`` (controller 2: augmented
plant, well-posedness, gamma bisection, freqsep, eq. 7.13), ``verify`` (plant models and the
full-order verification). The stage is :mod:`rotorcli.synth`.
"""
