"""frde.solver: the physics (material law, finite elements, actuator problems). No web, no DB."""

__version__ = "0.5.0"
