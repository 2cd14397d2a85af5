"""The bundled example buildings: a corridor, a two-storey building and a terrace of such buildings, scanned by a
simulated terrestrial laser scanner."""

from examples.building.terrace import generate_terrace
from examples.building.write import generate_building, generate_example

__all__ = ["generate_building", "generate_example", "generate_terrace"]
