"""Physical ranges of a rig's numbers, SI: the limits the rig schema (rotorcli.config)
checks a config against, and the artifact readers check stored values against (so a
reader needs no schema machinery to use them)."""

from __future__ import annotations

from .units import Range

# -- physical ranges of the rig's numbers, SI ----------------------------------------------
# Wide enough for any real rotor rig; narrow enough that no value reaches the linear algebra
# as inf/NaN or as a magnitude that drowns the rest of the model in round-off, and that no
# count makes a run take hours. Every message states the range ("allowed: ...").
ELEMENT_LENGTH = Range(1e-4, 100.0, "length")      # one beam element
DIAMETER = Range(1e-3, 10.0, "length")             # element od, disc diameter
BORE = Range(0.0, 10.0, "length")                  # element id, disc bore, disc thickness
AXIAL_POSITION = Range(-1e3, 1e3, "length")        # z0 of a member
MODULUS = Range(1e5, 1e13, "modulus")              # rubber .. diamond is 1e6 .. 1.2e12 Pa
DENSITY = Range(1.0, 1e5, "density")               # osmium is 2.26e4 kg/m^3
MASS = Range(1e-6, 1e6, "mass")                    # a disc, a plate, an unbalance mass
INERTIA = Range(0.0, 1e7, "inertia")               # Id, Ip of a disc
STIFFNESS = Range(0.0, 1e14, "stiffness")          # supports, couplings; a pin as 1e9 .. 1e13
CROSS_STIFFNESS = Range(-1e10, 1e10, "stiffness")  # kxy, kyx (oil films, seals: 1e6 .. 1e8)
DAMPING = Range(0.0, 1e5, "damping")               # squeeze-film dampers reach ~1e5 N s/m
CROSS_DAMPING = Range(-1e5, 1e5, "damping")
ROT_STIFFNESS = Range(0.0, 1e14, "rot_stiffness")
ROT_DAMPING = Range(0.0, 1e3, "rot_damping")       # a bearing's c x width^2 is ~1 N m s/rad
RAYLEIGH_MASS = Range(0.0, 1e3, "rate")            # C = mass * M: zeta = mass / (2 w)
RAYLEIGH_STIFFNESS = Range(0.0, 1e-2, "time")      # C = stiffness * K: zeta = stiffness w / 2
GAP = Range(1e-5, 0.1, "length")                   # magnetic air gap, touchdown clearance
BIAS_CURRENT = Range(0.0, 1e3, "current")          # and below the bearing's current_limit
CURRENT_LIMIT = Range(1e-3, 1e3, "current")
CURRENT_GAIN = Range(1e-6, 1e6, "current_gain")    # ki, N/A
BEARING_STIFFNESS = Range(-1e10, 0.0, "stiffness")  # Ky of eq. 5.12 (given or from coil data)
POLE_AREA = Range(1e-8, 1.0, "area")
SPEED = Range(0.0, 1e5, "frequency")               # speeds and analysis frequencies, Hz
ANGLE = Range(-3600.0, 3600.0, "angle")            # phases, degrees (ten turns either way)
UNBALANCE_RADIUS = Range(1e-5, 10.0, "length")
MAX_UNBALANCE = 1.0                                # kg m: mass x radius of one unbalance
TURNS = (1, 100_000)                               # coil turns of a magnetic bearing
REPEAT = (1, 1000)                                 # repeat of one element row
N_MODES = (1, 200)                                 # analysis.n_modes
CAMPBELL_SPEEDS = (2, 2000)                        # analysis.campbell_speeds
RESPONSE_SPEEDS = (2, 20_000)                      # analysis.response_speeds
SV_POINTS = (2, 20_000)                            # analysis.sv_points
MAX_NODES = 2000                                   # all members together: 8000 DOFs
#: `rotor build`'s floating-point operations (see :func:`build_flop`): up to half a minute
#: of one core; the bundled rigs need 2.4e10 (thesis_rig, 2 s) and 1.1e11 (case_study, 5 s)
MAX_BUILD_FLOP = 3e11
#: complex phasors the unbalance response holds at once (response_speeds x DOFs): 160 MB
MAX_RESPONSE_VALUES = 10_000_000
NAME_MAX = 100                                     # characters of a name
