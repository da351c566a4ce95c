"""Small rigs (not the thesis's) shared by several test files, as YAML-ready dicts."""

#: one-bearing rig: a hollow rotor on soft end mounts with a disc, a secondary shaft clamped
#: at one end, one magnetic bearing (x1, y1) and one internal + one external sensor pair
TINY = {
    "name": "tiny", "description": "one-bearing test rig of tests/rigs.py",
    "materials": {"steel": {"E": 2.1e11, "density": 7850}},
    "members": [
        {"name": "rotor", "rotating": True, "material": "steel", "node_prefix": "R",
         "damping": {"stiffness": 4e-5},
         "elements": [{"length": 0.1, "od": 0.06, "id": 0.05, "repeat": 4}]},
        {"name": "shaft", "material": "steel", "node_prefix": "S", "z0": -0.1,
         "damping": {"stiffness": 3e-5},
         "elements": [{"length": 0.1, "od": 0.02, "repeat": 3}]}],
    "discs": [{"name": "disc", "node": "R3", "mass": 0.8, "diameter": 0.1, "thickness": 0.02}],
    "supports": [{"name": "end_a", "node": "R1", "k": 6e4, "kr": 20},
                 {"name": "end_b", "node": "R5", "k": 4e4, "kr": 20},
                 {"name": "clamp_a", "node": "S1", "k": 1e7, "kr": 1e4},
                 {"name": "clamp_b", "node": "S2", "k": 1e7, "kr": 1e4}],
    "magnetic_bearings": [{"name": "mb", "rotor_node": "R3", "shaft_node": "S4",
                           "axes": ["x1", "y1"], "turns": 100, "pole_area": 0.6e-4,
                           "gap": 0.6e-3, "bias_current": 2.5, "current_limit": 5.0,
                           "clearance": 0.3e-3}],
    "sensors": {"internal": [{"name": "i1", "rotor_node": "R2", "shaft_node": "S3",
                              "axes": ["x1", "y1"]}],
                "external": [{"name": "e1", "rotor_node": "R2", "axes": ["x1", "y1"]}]},
    "speed_range": {"min": 0, "max": 100},
}
