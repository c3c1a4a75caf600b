"""Likelihood families for relative differences and their ranking (thesis §4.3, Appendix A)."""
