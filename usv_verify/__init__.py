"""usv-verify: verification and safety analysis of fixed-time prescribed-performance
shared control for unmanned surface vehicles.

The modules map onto the paper ("Adaptive State Feedback Shared Control for
Unmanned Surface Vehicle With Fixed-Time Prescribed Performance Control"):

=====================  ==============================================
module                 paper
=====================  ==============================================
``plant``              eq. 1-6, 17 (3-DOF vessel, CyberShip II default)
``performance``        eq. 7-10, 15-16 (envelope psi, error transformation)
``controller``         eq. 21-37 (filter, virtual control, tau, adaptation)
``baselines``          Fig. 5-6 comparison controllers (classic PPC, no PPC)
``constraints``        eq. 18-19, Assumption 1, Remark 4 (P_a and its groups)
``shared``             eq. 20, 46-48 (safe/hysteresis/dangerous, k_sf, u_s)
``human``              joystick models u_h (section IV)
``reference``          desired trajectories eta_d
``scenarios``          the paper's four cases (Fig. 3-4)
``simulator``          batched fixed-step integration, results, summaries
=====================  ==============================================
"""

__version__ = "0.1.0"
