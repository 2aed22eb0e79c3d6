"""usv-verify: verification and safety analysis of fixed-time prescribed-performance
shared control for unmanned surface vehicles.

The subpackages are layers, each importing only those before it in this list:

=================  ================================================================
subpackage         what (paper)
=================  ================================================================
``model``          the vessel, envelopes, filter, controller, set, switch, inputs (eq. 1-37, 46-48)
``sim``            the batched sampled-data loop, its engines and executors (eq. 2 integrated)
``scenarios``      the scenario bundle, scenario files, the paper's four cases (section IV)
``analyses``       symbolic checks, certificates, the invariance search, margins
``claims``         the claims registry: every claim of the paper with its verdict
``output``         the safety report and its figures
=================  ================================================================

Beneath them the flat base modules ``errors``, ``verdicts``, ``profiles``, ``_validate`` and
``_fast``; above them ``cli``. ``tests/test_architecture.py`` keeps the layering.
"""

__version__ = "0.1.0"
