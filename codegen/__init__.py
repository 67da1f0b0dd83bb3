"""ehss code generator: bench config -> fixed-point C for the laminar-flow compensator and P loop."""

__version__ = "0.1.0"
