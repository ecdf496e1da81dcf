"""The synthetic city's vocabulary: pixel classes, building materials and district types.

Plain integer codes shared by the plan (:mod:`wag.world.plan`), the block generators
(:mod:`wag.world.blocks`), the rasteriser and the renderers. The class is layer ``cls`` of a
rasterised chunk, the material layer ``mat``; district types index :data:`DISTRICT_NAMES`.
"""

# ---- pixel classes (layer ``cls``) ----------------------------------------------------------
GRASS, ROAD, SIDEWALK, MARK_W, MARK_Y, BUILDING, WATER, TREE = 0, 1, 2, 3, 4, 5, 6, 7
RAIL, PARKING, YARD, PLAZA, BEACH, ALLEY, TRACK, DIRT = 8, 9, 10, 11, 12, 13, 14, 15
#: parked car (only in a capture's panoramas: cars are drawn per capture, never in the layers)
CAR = 16
N_CLASSES = 17

# ---- building materials (layer ``mat``) ------------------------------------------------------
BRICK_RED, BRICK_BROWN, CONCRETE, GLASS, TAR, METAL, STONE, SHINGLE = 0, 1, 2, 3, 4, 5, 6, 7
PASTEL, TERRACOTTA, TEAL = 8, 9, 10
N_MATERIALS = 11
MATERIAL_NAMES = (
    "brick_red",
    "brick_brown",
    "concrete",
    "glass",
    "tar",
    "metal",
    "stone",
    "shingle",
    "pastel",
    "terracotta",
    "teal",
)

# ---- district types --------------------------------------------------------------------------
RES_A, RES_B, RES_C, MIDRISE, CORE, INDUSTRIAL, PARK = 0, 1, 2, 3, 4, 5, 6
HDB, CONDO, LANDED, BUSINESS = 7, 8, 9, 10
#: the training styles' own districts: Manhattan-like towers and walk-ups, San Francisco-like row
#: houses, Seattle-like detached houses in big wooded yards and forested greenbelts
TOWER, WALKUP, ROWHOUSE, DETACHED, FOREST = 11, 12, 13, 14, 15
DISTRICT_NAMES = (
    "residential-A",
    "residential-B",
    "residential-C",
    "midrise",
    "core",
    "industrial",
    "park",
    "hdb",
    "condo",
    "landed",
    "business",
    "tower",
    "walkup",
    "rowhouse",
    "detached",
    "forest",
)
#: district types whose local streets have grass parkways and where blocks have alleys
RESIDENTIAL = (RES_A, RES_B, RES_C, DETACHED)
