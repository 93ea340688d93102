import numpy as np
import pytest

from closed_forms import beam_frequencies, rayleigh_zetas
from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_SECTION4_BRIDGE, Bridge


def test_frequencies_match_closed_form():
    b = LOU_ZENG_2007_BRIDGE
    ref = beam_frequencies(20.0, 2.943e10 * 3.81, 3.4088e4, 15)
    np.testing.assert_allclose(b.circular_frequencies(15), ref, rtol=1e-13)


def test_section4_first_frequency_as_printed():
    # Lou & Zeng (2007), Section 4: omega_1 = 20.847 rad/s (printed to 5 digits)
    w1 = LOU_ZENG_2007_SECTION4_BRIDGE.circular_frequencies(1)[0]
    assert abs(w1 - 20.847) < 0.0015


def test_rayleigh_damping_gives_zeta_on_first_two_modes_whatever_n():
    b = LOU_ZENG_2007_BRIDGE
    z = b.modal_damping_ratios(5)
    np.testing.assert_allclose(z[:2], 0.025, rtol=1e-12)
    np.testing.assert_allclose(z, rayleigh_zetas(20.0, 2.943e10 * 3.81, 3.4088e4, 0.025, 5), rtol=1e-12)
    # one mode: still fitted on omega_1 and omega_2 of the beam
    np.testing.assert_allclose(b.modal_damping_ratios(1), 0.025, rtol=1e-12)


def test_material_damping_constant_eq48():
    b = Bridge(span=20.0, E=2.943e10, I=3.81, mass=3.4088e4, damping_constant=1e-3)
    m, c, k = b.modal_matrices(3)
    j = np.arange(1, 4)
    np.testing.assert_allclose(c, 1e-3 * 10.0 * 2.943e10 * 3.81 * (j * np.pi / 20) ** 4, rtol=1e-13)


@pytest.mark.parametrize("field,value", [("span", 0.0), ("E", -1.0), ("I", 0.0), ("mass", float("nan")),
                                         ("damping_ratio", -0.01)])
def test_bad_bridge_raises_naming_parameter(field, value):
    kw = dict(span=20.0, E=2.943e10, I=3.81, mass=3.4088e4)
    kw[field] = value
    with pytest.raises(ValueError, match=f"bridge.{field}"):
        Bridge(**kw)
