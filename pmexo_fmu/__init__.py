"""pmexo-fmu: FMI co-simulation of a pneumatic-muscle knee exoskeleton and its MIMO
sliding-mode controller.

The pure model (``pmexo_fmu.model``) needs only the Python standard library, so
that it can travel inside FMUs; importing this package imports nothing else.
"""

__version__ = "0.1.0"
