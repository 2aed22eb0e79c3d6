"""Every claim of the paper as a registered check with a verdict.

Importing this package imports every check module, which registers its claims
in :data:`REGISTRY` (ids are stable; ``usv-verify claims`` lists them); the claims built from the shipped
scenario files are built when the registry is first read, not at import. Checks run in a
:class:`RunContext` (:mod:`usv_verify.claims.context`). A user's own claims come from plugin modules
(installed ``usv_verify.claims`` entry points, ``--plugin``), loaded by the CLI, never at import:
:mod:`usv_verify.claims.plugins`.
"""

from .context import RunContext
from .registry import (REGISTRY, Claim, ClaimRun, Method, claim, claim_ids, defer, get_claim, register_group, run_claim,
                       run_claims)
from . import closed_loop, envelope, feasibility_claims, symbolic_claims  # noqa: F401  (registration side effects)
from . import invariance_claims, switch_claims  # noqa: F401
from . import controller_claims, plant_claims  # noqa: F401  (registration side effects)
from . import margin_claims  # noqa: F401
from . import continuous_claims  # noqa: F401
from . import handover_claims  # noqa: F401  (the hand-over claims)

__all__ = [
    "REGISTRY", "Claim", "ClaimRun", "Method", "RunContext", "claim", "claim_ids", "defer", "get_claim",
    "register_group", "run_claim", "run_claims",
]
