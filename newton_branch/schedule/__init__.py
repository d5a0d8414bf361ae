"""GPU schedules (paper Sec. III-C): how a plan's fronts are grouped onto workers. Pure Python, no Warp.

``Schedule`` (``schedule``) partitions the fronts into groups and launches; ``tiles`` states how a
front class runs on shared-memory tiles under a budget (plain or split factor).
"""

from .schedule import (  # noqa: F401 - the package's public names
    CPU_TILE_ARENA_BYTES,
    DEFAULT_INSTANCES_PER_BLOCK,
    DEFAULT_TILE_BLOCK_DIM,
    FRONT_BLOCK_DIM,
    KINDS,
    MAX_BLOCK_DIM,
    SPECIALIZED_KINDS,
    STORAGE,
    TILE_KINDS,
    Schedule,
    Worker,
)
from .tiles import TILE_ALIGN_BYTES, TileLayout, tile_layout  # noqa: F401
