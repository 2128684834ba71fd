"""CoDrive: closed-loop autonomous mobility-on-demand experiments (CoDriveVLM, Liu et al. 2025)."""

__version__ = "0.1.0"
