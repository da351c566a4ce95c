"""rotor: a pipeline for flexible rotors coupled through magnetic bearings to flexible shafts.

The command-line tool ``rotor`` is a thin layer over this library; every stage can also be
used from Python, e.g. ``from rotorcli.fe.assembly import assemble``.
"""

__version__ = "0.1.0"
