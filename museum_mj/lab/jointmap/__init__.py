"""The joint map of the readings (issue 15): a global design over the continuous open choices
(`space`), its sweep grid, and the analysis of its results (`report`); the command line is
`python -m museum_mj.lab.jointmap` (`__main__`)."""

from museum_mj.lab.jointmap.space import KEYS, REFERENCE, SPACE, design, problem, write_grid

__all__ = ["KEYS", "REFERENCE", "SPACE", "design", "problem", "write_grid"]
