"""Analyses of the model: symbolic checks (``symbolic``), certificates and feasibility of the sets
(``feasibility``), the adversarial search for exits of P_a (``invariance``) and the linearized
margins (``margins``). They return result objects; claims and reports only read them.
"""
