"""gcf-mesh: grouping consistent formation control, simulated and distributed over Zenoh."""

__all__ = ["__version__"]

__version__ = "0.1.0"
