"""Traces → statistics, the paper's MJLS theory, the Markov-order test and plots.

Works on pandas DataFrames and numpy arrays only (no SimPy); see design.md §8.
"""

__all__: list[str] = []
