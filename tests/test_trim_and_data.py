"""The shipped tail area and table are what their generators make."""

from pathlib import Path

import numpy as np
import pytest

import sim_core
from sim_core.flat_plate import TABLES, coefficients, table_text
from sim_core.trim import size_horizontal_tail


def test_shipped_tail_area_is_the_sized_one(cfg):
    """Data consistency: the shipped tail area is what the sizing rule gives (the trim's physics
    is checked in test_hand_derivations.test_trim_is_an_equilibrium_glide)."""
    assert size_horizontal_tail(cfg) == pytest.approx(cfg.tail.horizontal.area_m2, abs=0.002)


@pytest.mark.parametrize("name", sorted(TABLES))
def test_shipped_table_matches_generator(name):
    shipped = (Path(sim_core.__file__).parent / "data" / name).read_text()
    assert shipped == table_text(TABLES[name])


def test_flat_plate_table_shape():
    a = np.arange(-180, 181, 1.0)
    c = coefficients(a)
    assert np.max(c[:, 0]) == pytest.approx(1.0, abs=0.02)  # the paper's C_L,W,max
    assert c[270, 1] == pytest.approx(1.2 + 0.02)  # 90 deg: CD90 + friction
    assert np.allclose(c[::-1, 0], -c[:, 0], atol=1e-12)  # CL odd
    assert np.allclose(c[::-1, 1], c[:, 1], atol=1e-12)  # CD even
    assert np.allclose(c[180 + 30, 0], -c[180 + 150, 0])  # reversed flow: CL(180-a) = -CL(a)
