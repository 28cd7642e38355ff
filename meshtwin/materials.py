"""Radio materials at 60 GHz: the one home for material parameters and the class -> material table.

Each material is a frequency-independent set of parameters evaluated at the 60 GHz carrier, so
that Sionna RT never has to evaluate an ITU material outside its validity range (ITU brick and
marble raise at 60 GHz; see ``docs/notes/sionna-rt-2.2-on-cpu.md`` §2).

Sources:

* [P2040]  ITU-R P.2040-1 (2015), Table 3: eps_r = a f^b, sigma = c f^d [S/m] with f in GHz,
  evaluated at f = 60 GHz. These match Sionna RT 2.2's ITU materials at 60 GHz.
* [P2040x] The same table extrapolated beyond its stated frequency range (brick: 1-40 GHz).
* [S28]    Sionna RT 2.2's ``asphalt_concrete`` at 28 GHz (4.83, 1.13 S/m), held constant up to
  60 GHz (undefined there in Sionna).
* [S59.9]  Sionna RT 2.2's ITU ``marble`` evaluated at 59.9 GHz (7.074, 0.244 S/m); at exactly
  60 GHz it raises because float32(60e9) lies above its 1-60 GHz range.
* [AZ07]   S. I. Alekseev, M. C. Ziskin, "Human skin permittivity determined by millimeter wave
  reflection measurements", Bioelectromagnetics 28(5), 2007: eps* = 7.98 - j 10.90 at 60 GHz,
  i.e. sigma = 2 pi f eps0 eps'' = 36.4 S/m.
* [EMA]    Engineering choice: an effective medium for a tree crown (mostly air with leaves), a
  weak reflector that scatters diffusely; not a measured value.

Scattering coefficients (the share of reflected energy scattered diffusely, Sionna's ``S``) are
engineering choices that follow the surface roughness relative to the 5 mm wavelength.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

from meshtwin.classes import CLASSES

__all__ = [
    "CLASS_MATERIAL",
    "ITU_MATERIAL_MAP",
    "MATERIALS",
    "RadioMaterialSpec",
    "material_for_class",
]


@dataclasses.dataclass(frozen=True)
class RadioMaterialSpec:
    """Parameters of one radio material at the carrier.

    Attributes
    ----------
    name : str
        Key in :data:`MATERIALS` (and the Sionna material name).
    relative_permittivity : float
        Real relative permittivity eps_r (dimensionless, >= 1).
    conductivity_s_per_m : float
        Conductivity sigma [S/m].
    scattering_coefficient : float
        Share S in [0, 1] of the reflected field amplitude scattered diffusely.
    xpd_coefficient : float
        Cross-polarisation discrimination coefficient K_x in [0, 1].
    thickness_m : float
        Slab thickness [m] (used by Sionna for transmission).
    source : str
        Where the numbers come from (see the module docstring).
    """

    name: str
    relative_permittivity: float
    conductivity_s_per_m: float
    scattering_coefficient: float
    xpd_coefficient: float
    thickness_m: float
    source: str

    def __post_init__(self) -> None:
        if self.relative_permittivity < 1.0:
            raise ValueError(f"material {self.name!r}: relative_permittivity must be >= 1")
        if self.conductivity_s_per_m < 0.0:
            raise ValueError(f"material {self.name!r}: conductivity must be >= 0")
        for field in ("scattering_coefficient", "xpd_coefficient"):
            if not 0.0 <= getattr(self, field) <= 1.0:
                raise ValueError(f"material {self.name!r}: {field} must lie in [0, 1]")
        if self.thickness_m <= 0.0:
            raise ValueError(f"material {self.name!r}: thickness_m must be positive")


def _p2040(a: float, b: float, c: float, d: float, f_ghz: float = 60.0) -> tuple[float, float]:
    return a * f_ghz**b, c * f_ghz**d


_CONCRETE = _p2040(5.24, 0.0, 0.0462, 0.7822)
_GLASS = _p2040(6.31, 0.0, 0.0036, 1.3394)
_WOOD = _p2040(1.99, 0.0, 0.0047, 1.0718)
_BRICK = _p2040(3.91, 0.0, 0.0238, 0.16)

#: Every radio material meshtwin uses, by name.
MATERIALS: MappingProxyType[str, RadioMaterialSpec] = MappingProxyType(
    {
        m.name: m
        for m in (
            RadioMaterialSpec("concrete", *_CONCRETE, 0.2, 0.1, 0.2, "[P2040]"),
            RadioMaterialSpec("glass", *_GLASS, 0.0, 0.0, 0.01, "[P2040]"),
            RadioMaterialSpec("metal", 1.0, 1e7, 0.05, 0.0, 0.002, "[P2040]"),
            RadioMaterialSpec("wood", *_WOOD, 0.2, 0.1, 0.05, "[P2040]"),
            RadioMaterialSpec("brick", *_BRICK, 0.3, 0.1, 0.2, "[P2040x]"),
            RadioMaterialSpec("marble", 7.074, 0.2439, 0.1, 0.1, 0.2, "[S59.9]"),
            RadioMaterialSpec("asphalt", 4.83, 1.13, 0.3, 0.1, 0.1, "[S28]"),
            RadioMaterialSpec("vegetation", 1.5, 0.1, 0.6, 0.3, 0.5, "[EMA]"),
            RadioMaterialSpec("body", 7.98, 36.4, 0.1, 0.1, 0.05, "[AZ07]"),
        )
    }
)

#: Default material of each class (what the twin assigns to a detected object). Buildings default
#: to concrete; a building segment known to be glazed uses "glass" instead.
CLASS_MATERIAL: MappingProxyType[str, str] = MappingProxyType(
    {
        "none": "concrete",
        "ground": "asphalt",
        "building": "concrete",
        "tree": "vegetation",
        "pole": "metal",
        "sign": "metal",
        "car": "metal",
        "van": "metal",
        "bus": "metal",
        "truck": "metal",
        "person": "body",
    }
)


def material_for_class(class_name: str) -> RadioMaterialSpec:
    """The default radio material of a class; raises ValueError for an unknown class."""
    try:
        return MATERIALS[CLASS_MATERIAL[class_name]]
    except KeyError:
        raise ValueError(
            f"unknown class {class_name!r}; expected one of {', '.join(CLASSES)}"
        ) from None


#: Sionna/ITU material type -> meshtwin material, used when a foreign XML scene is imported. ITU
#: types defined at 60 GHz map to the same parameters; brick and marble (undefined at 60 GHz in
#: Sionna) map to their extrapolated entries. Other types need a scenario's ``material_map``.
ITU_MATERIAL_MAP: MappingProxyType[str, str] = MappingProxyType(
    {
        "concrete": "concrete",
        "glass": "glass",
        "metal": "metal",
        "wood": "wood",
        "brick": "brick",
        "marble": "marble",
    }
)
