"""wmr-fmu: wheeled mobile robot models as FMI co-simulation components."""

__version__ = "0.1.0"
