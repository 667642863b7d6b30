# Uncertainty study of the critical hunting speed (truck-dynamics uncertainty config/uncertainty.yaml).
# Distributions of parameters in SI units (names as in config/truck.yaml); every other
# parameter keeps its Appendix A value (or the value of --config/--set).
#   normal:    {distribution: normal, mean: M, std: S}          truncated to the allowed range
#   uniform:   {distribution: uniform, low: L, high: H}
#   lognormal: {distribution: lognormal, median: M, sigma: S}    (sigma of ln p; or mu: ln-median)
model: 10dof
samples: 1000          # base sample size N; with sobol: N (d + 2) V_cr evaluations in all
seed: 20240601         # same file and seed, same samples
sobol: true            # first-order and total Sobol indices (Saltelli scheme, Jansen estimator)
method: fast           # or "certified" (proven, slower)
speed_range_kmh: [3.6, 1500]
parameters:
  conicity: {distribution: uniform, low: 0.05, high: 0.4}       # new to worn wheels
  K_px:     {distribution: lognormal, median: 9.0e5, sigma: 0.25}
  K_py:     {distribution: lognormal, median: 3.9e5, sigma: 0.25}
  C_sx:     {distribution: normal, mean: 9.0e4, std: 1.5e4}
  m_w:      {distribution: normal, mean: 1117.9, std: 40.0}
