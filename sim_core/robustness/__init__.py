"""Robustness analysis (paper Secs. 4-6): sensitivity-method sigma levels over a design grid,
Monte Carlo, a resumable results store and the report."""
