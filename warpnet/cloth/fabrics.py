"""Fabric materials from textile measurements: the Kawabata evaluation system (KES-F) values in their own units, as a
:class:`~warpnet.ClothMaterial` in SI.

KES-F (Kawabata 1980, "The standardization and analysis of hand evaluation", 2nd ed., Textile Machinery Society of
Japan) reports per unit width of fabric, in gram-force (1 gf = 9.80665e-3 N) and centimetres:

* **Bending** B [gf cm^2/cm]: moment per unit width per unit curvature, the slope of M(K) between curvatures
  0.5 and 1.5 /cm. D [N m] = B x 9.80665e-3 N x 1e-4 m^2 / 1e-2 m = B x 9.80665e-5.
* **Shear** G [gf/(cm deg)]: shear force per unit width per degree of shear angle, the slope between 0.5 and 5
  degrees. G t [N/m] = G x 9.80665e-3 N / 1e-2 m x (180 / pi) /rad = G x 56.187.
* **Tensile** EMT [%]: the strain at the test's largest load, 500 gf/cm (490.33 N/m) for most fabrics. The
  secant stiffness k_s [N/m] = 490.33 / (EMT / 100). KES tensile curves are far from linear (the linearity LT of
  woven fabrics is 0.5-0.8): at small strain the fabric is softer than the secant says; the secant is what a
  linear law can take from EMT alone.
* **Weight** W [mg/cm^2]: rho_A [kg/m^2] = W x 1e-6 kg / 1e-4 m^2 = W x 0.01.

No preset is shipped: the values are the user's measurements (or a publication's), and each conversion above is
exact arithmetic on them.
"""

from __future__ import annotations

import math

from ..core.checks import positive
from .material import ClothMaterial

GF = 9.80665e-3
"""One gram-force [N]."""
KES_TENSILE_LOAD = 500.0
"""The KES-F tensile test's largest load [gf/cm]."""


def kes_bending(b: float) -> float:
    """D [N m] of a KES bending rigidity B [gf cm^2/cm]."""
    return positive("B", b, allow_zero=True) * GF * 1e-4 / 1e-2


def kes_shear(g: float) -> float:
    """G t [N/m] of a KES shear rigidity G [gf/(cm deg)]."""
    return positive("G", g, allow_zero=True) * GF / 1e-2 * (180.0 / math.pi)


def kes_tensile(emt: float, load: float = KES_TENSILE_LOAD) -> float:
    """Secant stretch stiffness k_s [N/m] of a KES extensibility EMT [%] at ``load`` [gf/cm]."""
    return positive("load", load) * GF / 1e-2 / (positive("EMT", emt) / 100.0)


def kes_weight(w: float) -> float:
    """rho_A [kg/m^2] of a KES weight W [mg/cm^2]."""
    return positive("W", w) * 1e-6 / 1e-4


def from_kawabata(
    *,
    weight: float,
    bending_warp: float,
    bending_weft: float,
    shear: float,
    emt_warp: float,
    emt_weft: float,
    tensile_load: float = KES_TENSILE_LOAD,
    **kwargs,
) -> ClothMaterial:
    """A :class:`~warpnet.ClothMaterial` of KES-F values (module docstring): W [mg/cm^2], B warp / weft
    [gf cm^2/cm], G [gf/(cm deg)], EMT warp / weft [%] at ``tensile_load`` [gf/cm]; other keywords (poisson,
    damping, warp_direction...) go to the material."""
    return ClothMaterial(
        kes_weight(weight),
        stretch_warp=kes_tensile(emt_warp, tensile_load),
        stretch_weft=kes_tensile(emt_weft, tensile_load),
        shear_stiffness=kes_shear(shear),
        bending_warp=kes_bending(bending_warp),
        bending_weft=kes_bending(bending_weft),
        **kwargs,
    )
