"""Output: the safety report (``report``), its figures (``figures``), templates, and atomic writes
(``atomic``). Reads claim runs and simulation results; computes no verdict.
"""
