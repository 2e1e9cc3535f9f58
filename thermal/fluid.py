"""Pore fluid properties of the heat network."""

from __future__ import annotations

from dataclasses import dataclass

from ._checks import positive_scalar, real_scalar

__all__ = ["Fluid"]


@dataclass(frozen=True)
class Fluid:
    """Pore fluid properties (SI); defaults: water at 20 °C.

    Attributes
    ----------
    density : float  [kg/m³]
    heat_capacity : float  specific [J/(kg K)]
    conductivity : float  [W/(m K)]
    viscosity : float  [Pa s]
    expansion : float  volumetric thermal expansion :math:`\\beta_f` [1/K]
    """

    density: float = 998.0
    heat_capacity: float = 4182.0
    conductivity: float = 0.6
    viscosity: float = 1.0e-3
    expansion: float = 2.1e-4

    def __post_init__(self):
        for name, unit in (("density", "kg/m^3"), ("heat_capacity", "J/(kg K)"),
                           ("viscosity", "Pa s")):
            positive_scalar(f"fluid {name}", getattr(self, name), unit)
        positive_scalar("fluid conductivity", self.conductivity, "W/(m K)", allow_zero=True)
        real_scalar("fluid expansion", self.expansion, "1/K")

    @property
    def prandtl(self) -> float:
        """Prandtl number :math:`c_p \\mu / k` [-]."""
        return self.heat_capacity * self.viscosity / max(self.conductivity, 1e-300)

