"""Earth model: geodetic round trips, normal gravity against Somigliana, Gamma by FD."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from insgnss import earth

# Edge cases: poles, equator, antimeridian, negative and large heights
EDGE = [
    (90.0, 0.0, 0.0),
    (-90.0, 123.0, 100.0),
    (90.0, 180.0, -1000.0),
    (0.0, 0.0, 0.0),
    (0.0, 180.0, 1e5),
    (0.0, -180.0, -1000.0),
    (45.0, 179.999999, 500.0),
    (-45.0, -179.999999, 500.0),
    (89.999999, 10.0, 1e5),
    (-0.000001, 90.0, -1000.0),
]


@pytest.mark.parametrize("lat_deg, lon_deg, h", EDGE)
def test_geodetic_round_trip_edge_cases(lat_deg, lon_deg, h):
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    r = earth.geodetic_to_ecef(lat, lon, h)
    g = earth.ecef_to_geodetic(r)
    r2 = earth.geodetic_to_ecef(g.lat, g.lon, g.h)
    # 1e-6 m is 1.6e-13 of the radius: a few ulp of the coordinates
    assert np.linalg.norm(r2 - r) < 1e-6
    assert abs(g.h - h) < 1e-6
    if abs(lat_deg) < 90:
        assert abs(g.lat - lat) * earth.A < 1e-6


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-90, 90),
    st.floats(-180, 180),
    st.floats(-1e3, 1e5),
)
def test_geodetic_round_trip_property(lat_deg, lon_deg, h):
    r = earth.geodetic_to_ecef(np.radians(lat_deg), np.radians(lon_deg), h)
    g = earth.ecef_to_geodetic(r)
    assert np.linalg.norm(earth.geodetic_to_ecef(g.lat, g.lon, g.h) - r) < 1e-6
    assert abs(g.h - h) < 1e-6


def test_vectorised_shapes():
    lat = np.radians(np.linspace(-90, 90, 7))
    r = earth.geodetic_to_ecef(lat, 0.3, 100.0)
    assert r.shape == (7, 3)
    g = earth.ecef_to_geodetic(r)
    np.testing.assert_allclose(g.h, 100.0, atol=1e-6)
    assert earth.C_ne(lat, 0.3).shape == (7, 3, 3)


def test_known_point_equator():
    np.testing.assert_allclose(earth.geodetic_to_ecef(0.0, 0.0, 0.0), [earth.A, 0, 0], atol=0)
    np.testing.assert_allclose(
        earth.geodetic_to_ecef(np.pi / 2, 0.0, 0.0), [0, 0, earth.B], atol=1e-9
    )


def test_wgs84_derived_constants():
    # NIMA TR8350.2 table 3.3 / 3.4 values
    assert abs(earth.J2 - 1.082629821313e-3) < 1e-14  # -sqrt(5) C20
    assert abs(earth.B - 6356752.3142) < 1e-4
    assert abs(earth.E2 - 6.69437999014e-3) < 1e-14


@pytest.mark.parametrize("lat_deg", [-90, -67.5, -45, -10, 0, 5, 30, 45, 60, 80, 89.99, 90])
def test_normal_gravity_matches_somigliana(lat_deg):
    lat = np.radians(lat_deg)
    g = earth.gravity_e(earth.geodetic_to_ecef(lat, 0.7, 0.0))
    # 0.01 mGal = 1e-7 m/s^2 (issue); the agreement is ~1e-10 (limited by the
    # published digits of gamma_e, gamma_p)
    assert abs(np.linalg.norm(g) - earth.somigliana(lat)) < 1e-9


@pytest.mark.parametrize("lat_deg", [0.0, 33.0, 71.0])
def test_gravity_normal_to_ellipsoid(lat_deg):
    # On the ellipsoid (an equipotential surface) gravity points along -up
    lat = np.radians(lat_deg)
    g = earth.gravity_e(earth.geodetic_to_ecef(lat, 0.2, 0.0))
    down = earth.C_ne(lat, 0.2)[:, 2]
    # sine of the angle (arccos would resolve only ~2e-8 rad)
    sin_ang = np.linalg.norm(np.cross(g / np.linalg.norm(g), down))
    assert sin_ang < 1e-10
    assert g @ down > 0


def test_free_air_gradient():
    lat = np.radians(45.0)
    g0 = np.linalg.norm(earth.gravity_e(earth.geodetic_to_ecef(lat, 0, 0.0)))
    g1 = np.linalg.norm(earth.gravity_e(earth.geodetic_to_ecef(lat, 0, 1000.0)))
    # normal free-air gradient ~0.3086 mGal/m at mid latitudes
    assert abs((g0 - g1) / 1000.0 - 3.086e-6) < 0.005e-6


@pytest.mark.parametrize("h", [0.0, 3000.0, 1e5])
def test_gradient_tensor_against_finite_differences(h):
    r = earth.geodetic_to_ecef(np.radians(37.0), np.radians(-122.0), h)
    G = earth.gravitation_gradient_e(r)
    step = 10.0
    fd = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        fd[:, j] = (earth.gravitation_e(r + e) - earth.gravitation_e(r - e)) / (2 * step)
    # central-difference truncation ~ step^2 * d3g ~ 100 * 6e-19 ~ 1e-16; rounding
    # |g| eps / step ~ 2e-16
    np.testing.assert_allclose(G, fd, atol=2e-14)
    np.testing.assert_allclose(G, G.T, atol=1e-20)
    assert abs(np.trace(G)) < 1e-18  # Laplace outside the masses
    # gravity gradient includes -Omega Omega
    Gg = earth.gravity_gradient_e(r)
    np.testing.assert_allclose(Gg - G, -earth.OMEGA_IE_SKEW @ earth.OMEGA_IE_SKEW, atol=1e-22)


def test_c_ne_columns():
    lat, lon = np.radians(30.0), np.radians(60.0)
    C = earth.C_ne(lat, lon)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-15)
    assert abs(np.linalg.det(C) - 1) < 1e-15
    # the down column points to the centre side along the ellipsoid normal
    r = earth.geodetic_to_ecef(lat, lon, 0.0)
    r_up = earth.geodetic_to_ecef(lat, lon, 1.0)
    np.testing.assert_allclose(r - r_up, C[:, 2], atol=1e-9)


@pytest.mark.parametrize("bad", [91.0, -100.0, 1.6])
def test_latitude_out_of_range(bad):
    with pytest.raises(ValueError, match="lat"):
        earth.geodetic_to_ecef(bad, 0.0, 0.0)


def test_degrees_hint():
    with pytest.raises(ValueError, match="degrees"):
        earth.C_ne(45.0, 10.0)


def test_bad_inputs():
    with pytest.raises(ValueError, match="shape"):
        earth.ecef_to_geodetic([1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        earth.gravity_e([np.nan, 0.0, 6.4e6])


def test_positions_near_the_centre_and_out_of_range_angles():
    # the limit is |r| >= 6.0e6 m (357 km below the polar surface): 1 m either side
    for fn in (earth.ecef_to_geodetic, earth.gravity_e, earth.gravitation_e,
               earth.gravitation_gradient_e):
        fn([6.0e6 + 1.0, 0.0, 0.0])
        with pytest.raises(ValueError, match=r"`r_e`.*6e\+06 m"):
            fn([6.0e6 - 1.0, 0.0, 0.0])
        with pytest.raises(ValueError, match=r"`r_e`.*km\?"):
            fn(np.array([[6378.137, 0.0, 0.0]]))
    # on the equator the point is A + h from the centre: h >= 6.0e6 - A = -378137 m
    earth.geodetic_to_ecef(0.0, 0.0, 6.0e6 - earth.A + 1.0)
    with pytest.raises(ValueError, match=r"`h`"):
        earth.geodetic_to_ecef(0.0, 0.0, 6.0e6 - earth.A - 1.0)
    # longitudes: up to 2 pi (a full turn either way) pass, beyond that they were degrees
    earth.geodetic_to_ecef(0.0, [-2.0 * np.pi, 2.0 * np.pi], 0.0)
    with pytest.raises(ValueError, match=r"`lon`.*degrees"):
        earth.C_ne(0.0, 2.0 * np.pi + 1e-6)
    with pytest.raises(TypeError, match=r"`h`"):
        earth.geodetic_to_ecef(0.0, 0.0, ["100"])
