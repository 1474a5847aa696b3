"""KES-F values to SI (warpnet.cloth.fabrics): each conversion against its unit arithmetic, and the bending length
of the converted material against Peirce's, computed in KES's own units."""

from __future__ import annotations

import math

import pytest

from warpnet.cloth.fabrics import from_kawabata, kes_bending, kes_shear, kes_tensile, kes_weight


def test_kes_units():
    assert kes_bending(1.0) == pytest.approx(9.80665e-5, rel=1e-12)  # gf cm^2/cm -> N m
    assert kes_shear(1.0) == pytest.approx(0.980665 * 180.0 / math.pi, rel=1e-12)  # gf/(cm deg) -> N/m per rad
    assert kes_tensile(5.0) == pytest.approx(490.3325 / 0.05, rel=1e-12)  # 500 gf/cm at 5 % strain
    assert kes_tensile(5.0, load=50.0) == pytest.approx(49.03325 / 0.05, rel=1e-12)
    assert kes_weight(20.0) == pytest.approx(0.2, rel=1e-12)  # mg/cm^2 -> kg/m^2
    with pytest.raises(ValueError, match="EMT"):
        kes_tensile(0.0)


def test_from_kawabata_bending_length_is_peirces():
    """c = (D / (rho_A g))^(1/3) of the SI material equals (B / W)^(1/3) in centimetres with B in gf cm and W in
    gf/cm^2 (1 mg = 1e-3 gf under standard gravity)."""
    kes = dict(weight=15.0, bending_warp=0.12, bending_weft=0.08, shear=0.9, emt_warp=4.0, emt_weft=7.5)
    mat = from_kawabata(**kes, poisson=0.2)
    d11, _, d22, _ = mat.bending_rigidity()
    c_si = (d22 / (mat.areal_density * 9.80665)) ** (1.0 / 3.0)
    c_cgs = (0.08 / (15.0 * 1e-3)) ** (1.0 / 3.0)  # [cm]
    assert c_si == pytest.approx(c_cgs * 1e-2, rel=1e-12)
    assert d11 / d22 == pytest.approx(1.5, rel=1e-12)
    assert (mat.warp, mat.weft) == pytest.approx((490.3325 / 0.04, 490.3325 / 0.075), rel=1e-12)
    assert mat.shear == pytest.approx(0.9 * kes_shear(1.0), rel=1e-12) and mat.poisson == 0.2
