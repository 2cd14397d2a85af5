"""The bundled example building: a corridor scanned by a simulated terrestrial laser scanner."""

from examples.building.write import generate_example

__all__ = ["generate_example"]
