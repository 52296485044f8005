"""otmfrac: Optimal Transportation Meshfree simulation of dynamic fracture in concrete."""
__version__ = "0.1.0"
