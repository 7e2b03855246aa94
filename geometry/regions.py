"""Physical region names shared by the geometry builder and the solver.

The names are defined once here; the solver looks regions up by name
(``mesh.subdomains[COIL_POS]``), never by gmsh tag number.
"""

ARMATURE = "ARMATURE"
CORE_LEGS = "CORE_LEGS"
CORE_ROOT = "CORE_ROOT"
COIL_POS = "COIL_POS"
COIL_NEG = "COIL_NEG"
SENSE_POS = "SENSE_POS"
SENSE_NEG = "SENSE_NEG"
GAP = "GAP"
AIR = "AIR"
#: Kelvin-transformed image of the exterior of the air disc.
AIR_EXTERIOR = "AIR_EXTERIOR"

#: Boundary of the air disc (A_z = 0 there with the Dirichlet option).
OUTER = "OUTER"
#: Boundary of the Kelvin image disc, tied node by node to ``OUTER``.
KELVIN_OUTER = "KELVIN_OUTER"
#: Physical point at the centre of the Kelvin disc: the point at infinity.
INFINITY = "INFINITY"

IRON_REGIONS = (ARMATURE, CORE_LEGS, CORE_ROOT)
COPPER_REGIONS = (COIL_POS, COIL_NEG, SENSE_POS, SENSE_NEG)
AIR_REGIONS = (GAP, AIR, AIR_EXTERIOR)
