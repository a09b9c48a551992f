"""BEV Scene Graph: the BEV detector, the navigation environment and metrics, and the BSG navigator."""

__version__ = "0.1.0"
