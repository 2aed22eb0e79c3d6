"""Linearized robustness margins of the FTPPC autonomy loop (plant plus controller), one concept a module.

The closed loop of eq. 2 (plant) and eq. 21, 22, 31, 36, 37 (controller) is
linearized about an operating point with the envelope time frozen, broken at
the plant input, and measured:

* :mod:`.operating_point` -- the 21 states, the operating points (a relative
  equilibrium of the frozen-time loop, or a sample of a simulated trajectory);
* :mod:`.linearization` -- central-difference Jacobians at a point;
* :mod:`.loops` -- the continuous and the sampled loop built from them
  (:class:`~.loops.LoopModel`), their channels and their stability;
* :mod:`.frequency_margins` -- gain, phase, delay and disk margins
  (loop-at-a-time, python-control) and the multi-loop disk margin;
* :mod:`.delays` -- delays in a loop (Pade, integer samples);
* :mod:`.crosscheck` -- every margin confronted with closed-loop eigenvalues;
* :mod:`.lyapunov` -- a Lyapunov certificate of the nominal closed loop.

Conventions
-----------
The loop is broken at the plant input: three channels, surge force (N), sway
force (N), yaw moment (N m). With the loop cut, an input ``u`` drives the
plant, the controller returns ``tau``, and the loop output is ``y = -tau``:
the loop transfer is ``L = K P`` with ``K = -d tau/d(plant state)`` and the
loop is closed by **negative feedback**, ``u = -y`` (= ``tau``), closed-loop
sensitivity ``(I + L)^-1``. Margins are loop-at-a-time: channel ``i`` is cut
and the other two stay closed (:mod:`.frequency_margins` defines each margin).

References: Skogestad and Postlethwaite, *Multivariable Feedback Control*
(2nd ed., 2005), sec. 2.4 and 9.1 (margins, loop-at-a-time); Seiler, Packard
and Gahinet, "An introduction to disk margins", IEEE Control Systems 40(5),
2020 (disk margins).

The package re-exports nothing: import each name from its module.
"""
