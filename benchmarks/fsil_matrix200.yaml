# The cluster benchmark's suite (benchmarks/bench_fsil_cluster.py): one scenario, a matrix of
# 10 F by 20 T_SR values, 200 cases; no expected status (each case meets by giving its verdict;
# the benchmark checks that every way of running gives each case the same one).
scenarios:
  - name: grid
    tags: [sweep]
    matrix:
      deployment.F: [0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.05, 1.2, 1.35]
      deployment.T_SR: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9]
