import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support import num_jac
from uhs_gym.geometry import (
    compose_point,
    compose_point_jacobians,
    compose_pose,
    compose_pose_jacobians,
    inverse_pose,
    wrap_angle,
)

pose_st = st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-math.pi, math.pi))


@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert abs(math.sin(w) - math.sin(a)) < 1e-6 and abs(math.cos(w) - math.cos(a)) < 1e-6


def test_wrap_angle_arrays():
    np.testing.assert_allclose(wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.5])),
                               [-math.pi, -math.pi, -math.pi, 0.5])


@settings(max_examples=100, deadline=None)
@given(pose_st, pose_st, st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
def test_composition_jacobians(a, b, p):
    a, b, p = np.array(a), np.array(b), np.array(p)
    ja, jb = compose_pose_jacobians(a, b)
    np.testing.assert_allclose(ja, num_jac(lambda q: compose_pose(q, b), a, angle_rows=(2,)),
                               atol=1e-5)
    np.testing.assert_allclose(jb, num_jac(lambda q: compose_pose(a, q), b, angle_rows=(2,)),
                               atol=1e-5)
    pa, pp = compose_point_jacobians(a, p)
    np.testing.assert_allclose(pa, num_jac(lambda q: compose_point(q, p), a), atol=1e-5)
    np.testing.assert_allclose(pp, num_jac(lambda q: compose_point(a, q), p), atol=1e-5)


@given(pose_st)
def test_inverse_pose(a):
    a = np.array(a)
    ident = compose_pose(a, inverse_pose(a))
    np.testing.assert_allclose(ident[:2], 0.0, atol=1e-9)
    assert abs(wrap_angle(ident[2])) < 1e-9
