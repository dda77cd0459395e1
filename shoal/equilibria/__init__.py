"""Undesirable equilibria of CLF-CBF QP controllers (thesis ch. 5).

Pure numpy/scipy: numbers in, numbers out. Modules:
  functions      quadratic CLF/CBF fields and class-K gains (5.115)-(5.116)
  qp             the generalised QP (5.1), its KKT multipliers (5.15)-(5.16), Thm 5.1.1
  stability      closed-loop Jacobian (5.35)/(5.50) and the thesis tests (Thms 5.1.4-5.1.6)
  finder         all interior and boundary equilibria (5.3)-(5.9) by multi-start root finding
  pencil         the quadratic LTI/driftless case: pencil, Q-function, z(lambda), S(lambda)
  compatibility  Lemma 5.3.2, Cor. 5.3.1.1 and the compatible Hessian (5.130)
  controllers    nominal, safety filter, adaptive (5.131)-(5.133), rotating (5.108)-(5.113)
  simulator      RK4 and a vectorised single-CBF closed loop
"""
