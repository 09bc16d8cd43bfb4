"""modbot: modular robot designs, simulation, and one learned visual-motor policy for any design."""

__version__ = "0.1.0"
