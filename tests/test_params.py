import numpy as np
import pytest

from envs.dynamics import input_matrix
from envs.params import PlantParams


def sig3(x: float) -> str:
    return f"{x:.3g}"


def test_table1_nominal_reproduced_to_three_digits():
    p = PlantParams.paper_nominal()
    assert sig3(p.m1) == "0.0172"
    assert sig3(p.m2) == "0.0158"
    assert np.isclose(p.V, 5.2071e-4, rtol=1e-4)


def test_table1_variation_reproduced_to_three_digits():
    p = PlantParams.paper_variation()
    assert p.M == 4.4
    assert sig3(p.m1) == "0.0344"
    assert sig3(p.m2) == "0.0316"
    assert sig3(p.V) == "0.00104"  # Table 1 prints 0.0010


def test_input_matrix_is_inverse_inertia_over_R():
    p = PlantParams.paper_nominal()
    A = input_matrix(p)
    inertia = np.array([[p.m1, p.m2], [p.m2, p.m1]])
    np.testing.assert_allclose(A, np.linalg.inv(inertia) / p.R, rtol=1e-12)
    # docs/model.md §2: A ≈ [[12400, −11400], [−11400, 12400]]
    np.testing.assert_allclose(A, [[12400, -11400], [-11400, 12400]], rtol=0.01)


def test_broadcast_over_robots():
    p = PlantParams(M=np.array([2.2, 4.4]))
    assert p.as_array().shape == (2, 5)
    assert input_matrix(p).shape == (2, 2, 2)


@pytest.mark.parametrize("field", ["M", "d", "R", "L", "J"])
def test_invalid_values_are_refused_by_name(field):
    with pytest.raises(ValueError, match=f"PlantParams.{field}"):
        PlantParams(**{field: -1.0})
    with pytest.raises(ValueError, match=f"PlantParams.{field}"):
        PlantParams(**{field: float("nan")})


def test_from_mapping_refuses_unknown_keys():
    with pytest.raises(ValueError, match="mass"):
        PlantParams.from_mapping({"mass": 3.0})
