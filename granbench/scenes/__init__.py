"""The paper's scenes: bed preparation, tilt to avalanche, slider deposition, point load, drag.

Each scene module holds a parameter dataclass (SI inside, dimensionless numbers at the edge),
the derived deck context and the pure functions that turn an engine's table into the scene's
result. Initial grain positions are generated here, deterministically from the seed, and given to
every engine as the same input table, so engines start from identical states.
"""
