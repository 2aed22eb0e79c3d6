"""The model of the paper: the vessel, the envelopes and error transformation, the nonlinear filter,
the FTPPC controller and its comparison controllers, the allowed set and its groups, the shared
switch, and the exogenous inputs (human joystick, reference, disturbance).

=================  ===============================================================
module             paper
=================  ===============================================================
``plant``          eq. 1-6, 17 (3-DOF vessel, CyberShip II default)
``performance``    eq. 7-10, 15-16 (envelope psi, error transformation)
``filter``         eq. 21-22 (nonlinear filter, adaptive gain)
``controller``     eq. 25-37 (virtual control, tau, adaptation, Remark 7)
``baselines``      Fig. 5-6 comparison controllers (classic PPC, no PPC)
``constraints``    eq. 18-19, Assumption 1, Remark 4 (P_a and its groups)
``shared``         eq. 20, 46-48 (safe/hysteresis/dangerous, k_sf, u_s)
``human``          joystick models u_h (section IV)
``reference``      desired trajectories eta_d
``disturbance``    environmental forces
=================  ===============================================================

This layer imports nothing of the package above the flat base modules (errors, validation).
"""
