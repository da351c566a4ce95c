"""Time-domain simulation of a rig: the virtual rig behind `rotor measure`.

- :mod:`.bearing`: the magnetic-bearing force law of eq. 5.9 and its linearisation (eq. 5.12).
- :mod:`.basis`: modal basis of the mechanical structure (undamped modes of M, K).
- :mod:`.kernel`: the numba-compiled fixed-step RK4 integrator with a discrete controller slot.
- :mod:`.engine`: the Python interface: plant, settings, :func:`~.engine.simulate`.
- :mod:`.truth`: the ``truth:`` section of a rig YAML (effects the nominal model leaves out).
- :mod:`.signals`: test signals (PRBS, impulse, rotating-force sweep, run-down profile).
- :mod:`.analysis`: sine fits of sweep records, FFT of impulse records.

Nothing here is imported by ``import rotorcli``; numba loads only when the engine is used.
"""
