"""Certified trajectories: one closed-loop run of the sampled-data loop under validated numerics.

The loop is the one of :mod:`usv_verify.sim.simulator` (``_NumpyLoop``), one scenario, in exact
real arithmetic, enclosed with python-flint ``arb`` balls:

* per control sample (period ``h = control_every dt``): the human's lever, the switch (eq. 20,
  47-48) on the state enclosure, engagement (filter and envelope reset), the FTPPC law (eq. 25-37)
  with its validity (inside the funnel, ``|z| < k``), the controller states advanced by explicit
  Euler over ``h``, the blend (eq. 46), then ``control_every`` plant steps with ``u_s`` held;
* per plant step ``[t, t + dt]`` (eq. 2, the exact flow, not RK4): an a-priori box ``E`` by
  Picard-Lindelof (``x0 + [0, dt] f(E, u) <= E``, inflated until it holds), then a Taylor series
  of order ``p`` whose coefficients come from the ODE's recursion by automatic differentiation in
  arb, with the Lagrange remainder ``x_p(E) dt^p``;
* the wrapping effect: the state (21 coordinates: eta, V, alpha_c, kappa_hat, Mhat') is kept as
  ``c + B s`` (Lohner's QR method). One control period is a map ``G``; its derivative over the
  enclosure comes from :class:`~usv_verify.analyses.intervals.Dual` (value and gradient balls), the
  image of the centre ``c`` from plain arb, and the mean-value form ``G(x) in G(c) + DG(X)(x - c)``
  gives the next ``c + B s`` with ``B`` the Q of a QR factorisation of ``mid(DG B)``. Naive interval
  propagation multiplies the width by about ``1 + dt |dtau/dx|`` per step (the controller's gains
  reach tens per second near the barrier), so it explodes within seconds; the mean-value form
  follows the loop's own (contracting) sensitivity instead;
* continuous time: on each step the margin ``g`` to every face is bounded below by the larger of
  ``min(g(t), g(t + dt)) - dt^2/8 max(sup g'', 0)`` and ``min_s g(t) + g'(t) s + inf g''/2 s^2``,
  with ``g''`` from the second Taylor coefficient over ``E``; the smallest margin's upper bound is the smallest upper bound at the grid points (which
  are points of the true trajectory);
* a decision that a ball cannot make (a row of eq. 20 on its threshold, the funnel, a wrap of the
  heading, a clip) stops the run: it is ``undecided`` at that time (uncertified).

One concept a module: :mod:`.arb_plant` (eq. 2 in arb: the plant, its Taylor series, the
disturbance), :mod:`.arb_controller` (the FTPPC law, eq. 7 and 21-37, in arb), :mod:`.enclosure`
(the certified loop: switch, blend, plant steps, the Lohner ``c + B s`` form, the margins) and
:mod:`.run` (:func:`~.run.certify_case`, the entry point; :func:`~.run.certify_witness`, which
replays an invariance witness; :func:`~.run.float_containment`, which compares the floating-point
simulator against the enclosure; the :class:`~.run.CertifyResult`). The package re-exports
nothing: import each name from its module.
"""
