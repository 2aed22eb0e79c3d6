"""Certificate-backed checks of Assumption 1, Lemma 1 and Remark 4 (section II.D, eq. 18-20).

Every check takes a :class:`~usv_verify.model.constraints.Polytope`
``P_a = {eta : S eta + T <= 0}`` (``S`` of shape ``(m, n)``) -- the paper's
four sets or any user-supplied one -- and returns a
:class:`~usv_verify.verdicts.CheckResult`:

* :func:`.assumption1.nonempty` -- ``assumption1.nonempty``: ``P_a`` is nonempty (Assumption 1);
* :func:`.compactness.bounded` -- ``assumption.compact``: ``P_a`` is compact (stated after
  Assumption 2);
* :func:`.assumption1.rank_condition` -- ``assumption1.rank``: ``rank(S_sel) < rank([S_sel T_sel])``
  for every choice of ``l in [n+1, m]`` rows (Assumption 1);
* :func:`.lemma1.max_violated` -- ``lemma1.literal``: Lemma 1 as printed, at any ``eta``
  at most ``n`` constraints are violated;
* :func:`.lemma1.max_active` -- ``lemma1.active``: at any point of ``P_a`` at most ``n``
  constraints are active (the sound content of Lemma 1);
* :func:`.lemma1.max_near` -- ``lemma1.near-b2``: the constraints within ``b2`` of their
  boundary at one point of ``P_a`` fit in one group (what eq. 20 needs);
* :func:`.remark4.groups_invertible` -- ``remark4.groups``: every group has an invertible
  ``S^i`` and ``N_c <= C(m, n)`` (Remark 4);
* :func:`.catalogue.check_all` -- all of them, in this order.

One concept a module: :mod:`.certificate_check` (the LP solve, the re-verification
tolerances and the :class:`~usv_verify.verdicts.CheckResult` of a check), :mod:`.assumption1`
(nonempty, rank condition), :mod:`.compactness`, :mod:`.enumeration` (the level-wise
enumeration of row families and its LPs), :mod:`.lemma1` (three readings), :mod:`.remark4`
(groups) and :mod:`.catalogue` (the claim ids and :func:`~.catalogue.check_all`). The package re-exports
nothing: import each name from its module.

How a verdict is earned
-----------------------
* ``proved`` (strength ``rigorous``): a certificate re-verified in exact rational
  arithmetic by :mod:`usv_verify.analyses.exact` -- points ``S x + T <= 0``
  exactly, multipliers ``y >= 0`` with ``S^T y = c`` exactly (rounded from the
  solver and, where rounding breaks the equality, repaired on the solver's
  support), exact ranks and determinants. A result whose certificates pass the
  numpy re-verification below but not the exact one is reported
  ``not-refuted`` with strength ``numerical`` (evidence ``exact_verification``
  lists what failed). ``falsified`` is ``rigorous`` when its witness passes the
  exact check, else ``numerical``.
* Before the exact step: a certificate re-verified in numpy -- a point of ``P_a``, Farkas
  multipliers, LP dual multipliers (a bounding box, or that a set of rows cannot
  be violated / active / near together), or an exhaustive enumeration whose
  every positive answer carries a verified point and every negative answer a
  verified dual certificate. Dual certificates computed in floating point have
  a residual ``r = S^T y - c``; where it is not exactly zero, the evidence
  states the radius ``||eta|| <= R`` within which the certificate is rigorous
  (``min_certificate_radius``; ``None`` means every residual was exactly 0).
* ``falsified``: a witness (point, direction, rows) re-verified in numpy.
* ``inconclusive``: the check ran but cannot decide -- an empty ``P_a`` where
  the claim is vacuous, an LP value inside the ambiguity band, or an
  enumeration budget (``max_lps``) exhausted.
* ``error``: the solver raised (``cvxpy.error.SolverError``), returned an
  unexpected status, or its answer failed re-verification. Never ``proved``.

Tolerances (explicit, module constants)
---------------------------------------
* A point ``x`` is in ``P_a`` when ``s_j x + t_j <= tol_j`` for every row with
  ``tol_j = FEAS_TOL (||s_j|| max(1, ||x||_inf) + |t_j|)``, the rounding scale
  of the row value; "active" means ``|s_j x + t_j| <= tol_j``.
* Literal Lemma 1: a set ``R`` of rows counts as simultaneously violable when
  ``max delta s.t. s_j eta + t_j >= delta ||s_j|| (j in R)`` exceeds
  ``VIOLATION_EPS = 1e-6`` (a distance, units of eta), and as impossible when
  the LP dual certifies ``delta <= 0``; anything else (an optimum in
  ``(0, eps]``, or in ``[-eps, 0]`` without a certificate) is ambiguous and
  turns a would-be ``proved`` into ``inconclusive``.
* Ranks: ``numpy.linalg.matrix_rank`` on row-normalised ``[S T]`` with
  ``tol = RANK_RTOL * max(1, sigma_max)``.

Two facts the checks rest on (proved here, in words)
----------------------------------------------------
* *(n+1)-subsets suffice for the rank condition.* ``rank(S_R) < rank([S_R T_R])``
  says (Rouche-Capelli) that ``S_R eta + T_R = 0`` has no solution, i.e. the
  hyperplanes of ``R`` have no common point. A solution for ``R`` solves every
  subset of ``R``, so a failing ``l``-subset (``l > n+1``) has failing
  ``(n+1)``-subsets; conversely a failing ``(n+1)``-subset is itself one of the
  ``l = n+1`` cases. Hence the condition for all ``l in [n+1, m]`` is
  equivalent to the condition for ``l = n+1`` alone.
* *The families enumerated are downward closed* (a subset of a simultaneously
  violable / active / near set is one too), so a level-wise (Apriori)
  enumeration that only extends members is exhaustive.

The rank condition implies ``lemma1.active`` but not conversely: it also
forbids ``n+1`` hyperplanes meeting *outside* ``P_a`` (e.g. redundant rows),
and it implies nothing about ``lemma1.literal`` (the hexagonal prism).

All LPs go through cvxpy with :data:`~.certificate_check.LP_SOLVER` (HiGHS). cvxpy warnings raised
during a solve are recorded in ``evidence["solver_warnings"]`` instead of being
raised or printed: they are part of the result a reader must see.
"""
