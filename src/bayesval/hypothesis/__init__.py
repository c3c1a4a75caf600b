"""Bayesian interval hypothesis tests on the location parameter of the likelihood (thesis §4.3–4.5)."""
