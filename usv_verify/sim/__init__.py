"""Simulation: the closed loop of the model advanced in time.

``types`` (modes, clocks, statuses, problems and results), ``simulator`` (the numpy reference
engine), ``compiled`` (the same loop as a numba kernel), ``ivp_reference`` (``solve_ivp`` with the
same sample-and-hold), ``continuous`` (the continuous-time loop of the theorems) and ``executor``
(process pools and Dask). Imports the model, never the layers above.
"""
