"""The bundled example buildings: a corridor, and a two-storey building, scanned by a simulated terrestrial
laser scanner."""

from examples.building.write import generate_building, generate_example

__all__ = ["generate_building", "generate_example"]
