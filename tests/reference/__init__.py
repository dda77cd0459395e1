"""The pre-optimisation controller-step implementation (lane and pair barriers, the QP wrapper,
the CBF/CPF/MPF math and the controllers that use them), copied unchanged at commit e039210
except for relative imports and one later fix made in both (the rotating CLF's QP rows scaled to
unit norm, shoal/equilibria/controllers.py) and one change of law made in both (the safety
filter's obstacle rows use each obstacle's sampled-data margin m = T L2 / (2 beta) of
shoal/control/sampled_margin.py instead of the constant h_margin = 0.01; the reference has no
disturbance, noise or lag terms, which are 0 in the benchmark case), and one in both for
clf_cbf (its lane rows carry the derived lane margin of margins_for_scenario scaled by the
command gauge rho(u), and a fallback never softens a lane or obstacle row: a QP with only the
vehicle rows relaxed, else stop; shoal/control/cbf.py), and one in both for cpf (the shared
pair rows of docs/cpf.md filter the gated QPs' rate and command: cpf_shared.py, ctrl_cpf.py,
copies of shoal/control/cpf_shared.py and agents/controllers/cpf.py). Kept as the equivalence
reference of tests/test_controller_speedups.py and the "before" column of
benchmarks/controllers.py; not used by Shoal itself."""
