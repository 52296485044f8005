"""Analysis of otmfrac results: energy balance, Banthia fracture energy, crack speed, figures."""
