"""The hopper as physics: parameters and units, problems, the hybrid PEA/SEA model (CasADi), costs, a hop as data."""
