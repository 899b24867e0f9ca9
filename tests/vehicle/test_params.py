"""Parameter sets: names, overrides, bad input."""

import jax
import pytest

from urbannav.errors import InputError
from urbannav.vehicle import params


def test_sets_and_overrides():
    assert set(params.PARAMETER_SETS) >= {"aerosonde-paper", "aerosonde"}
    book = params.aircraft("aerosonde")
    paper = params.aircraft()
    assert book.mass_kg == 11.0
    assert paper.mass_kg == params.PAPER_MASS_KG
    # inertia scaled with mass, geometry kept
    assert paper.Jy_kgm2 / book.Jy_kgm2 == pytest.approx(paper.mass_kg / book.mass_kg)
    assert paper.S_m2 == book.S_m2
    heavy = params.aircraft(mass_kg=25.0, thrust_max_n=80)
    assert heavy.mass_kg == 25.0 and heavy.thrust_max_n == 80.0
    # a pytree of floats
    leaves = jax.tree.leaves(paper)
    assert len(leaves) == len(params.AircraftParams._fields)
    assert all(isinstance(v, float) for v in leaves)


@pytest.mark.parametrize(
    ("name", "overrides", "field"),
    [
        ("cessna", {}, "vehicle.aircraft"),
        ("aerosonde-paper", {"mass": 3.0}, "vehicle.mass"),
        ("aerosonde-paper", {"mass_kg": -1.0}, "vehicle.mass_kg"),
        ("aerosonde-paper", {"S_m2": float("nan")}, "vehicle.S_m2"),
        ("aerosonde-paper", {"CL0": "x"}, "vehicle.CL0"),
        ("aerosonde-paper", {"thrust_min_n": 200.0}, "vehicle.thrust_min_n"),
    ],
)
def test_bad_input(name, overrides, field):
    with pytest.raises(InputError) as err:
        params.aircraft(name, **overrides)
    assert err.value.field == field
    bad = name if not overrides else next(iter(overrides))
    assert bad in err.value.one_line() or err.value.field.endswith(bad)
