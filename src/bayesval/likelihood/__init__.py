"""Likelihood families for relative differences and their ranking (thesis §4.3, Appendix A)."""

from bayesval.likelihood.families import FAMILIES, get_family
from bayesval.likelihood.ranking import Ranking, RankRow, rank_families

__all__ = ["FAMILIES", "get_family", "rank_families", "Ranking", "RankRow"]
