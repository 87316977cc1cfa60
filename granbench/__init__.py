"""granbench: objects sliding on granular slopes, studied with real DEM engines.

Data flows one way: scene/case parameters -> rendered deck -> engine run -> output files ->
pandas tables -> checks, diagrams and reports.
"""

__version__ = "0.1.0"
