"""bayesval: Bayesian hypothesis-testing validation of an abstract vehicle model against a reference.

The method follows Dineff, *Validation of Tractor-semitrailer Vehicle Model based on Bayesian
Hypothesis Testing*, Chalmers master's thesis 2021:78 ("the thesis" in docstrings).
"""

__version__ = "0.1.0"
