"""Studies over many optima or simulations: reproduce, sweeps, robustness, return maps, confirmation, tables."""
