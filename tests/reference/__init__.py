"""The pre-optimisation controller-step implementation (lane and pair barriers, the QP wrapper,
the CBF/CPF/MPF math and the controllers that use them), copied unchanged at commit e039210
except for relative imports and one later fix made in both (the rotating CLF's QP rows scaled to
unit norm, shoal/equilibria/controllers.py). Kept as the equivalence reference of
tests/test_controller_speedups.py and the "before" column of benchmarks/controllers.py; not
used by Shoal itself."""
