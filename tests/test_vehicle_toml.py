"""Parameter files: TOML round trip, overrides and validation errors naming the field."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tomllib

import railjax.vehicles as rv
from railjax.vehicles._toml import dumps

MODELS = rv.available()


def _same(a, b):
    # Leaves only: contact tables keep their profiles as static metadata (numpy arrays),
    # which tree-structure equality would compare by identity.
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        if eqx.is_array(x):
            assert x.dtype == y.dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_shipped_models():
    assert {"rjx-w1", "rjx-w1-4500", "bogie"} <= set(MODELS)


@pytest.mark.parametrize("name", MODELS)
def test_round_trip(name, tmp_path):
    model = rv.load(name)
    text = rv.to_toml(model)
    back = rv.from_toml(text)
    _same(model.params, back.params)
    assert back.name == model.name and back.sources == model.sources
    # Every reference model cites its sources.
    assert len(model.sources) >= 1
    path = tmp_path / f"{name}.toml"
    rv.save(model, path)
    _same(model.params, rv.load(str(path)).params)
    # Writing is idempotent.
    assert rv.to_toml(back) == text


def test_writer_values():
    data = {"a": 1.0e-5, "b": float("inf"), "s": 'quote " and \\ back', "t": True, "n": 3,
            "lst": [1.5, -2.0], "sub": {"x": 0.1, "deeper": {"y": -0.0}}, "empty": {}}
    back = tomllib.loads(dumps(data))
    assert back["a"] == 1.0e-5 and math.isinf(back["b"]) and back["s"] == data["s"]
    assert back["t"] is True and back["n"] == 3 and back["lst"] == [1.5, -2.0]
    assert back["sub"] == {"x": 0.1, "deeper": {"y": -0.0}} and back["empty"] == {}
    # Shortest round-trip repr: every float survives exactly.
    xs = [0.1 + 0.2, 1 / 3, 6.563e6 / 0.54219, 1e-300, 2.0**60]
    assert tomllib.loads(dumps({"x": xs}))["x"] == xs


def test_overrides():
    a = rv.load("rjx-w1", mu_n=4500.0)
    b = rv.load("rjx-w1-4500")
    _same(a.params, b.params)
    c = rv.load("bogie", vehicle__secondary__k_y=2e5, speed=61.0)
    assert float(c.params.vehicle.secondary.k_y) == 2e5
    assert float(c.params.operating.speed) == 61.0
    assert float(c.params.vehicle.primary.k_y) == 1.823e6
    d = rv.load("bogie", **{"wheel_rail.flange.k": 0.0})
    assert float(d.params.vehicle.wheel_rail.flange.k) == 0.0
    with pytest.raises(ValueError, match="ambiguous"):
        rv.load("bogie", k_y=1.0)
    with pytest.raises(ValueError, match="matches no parameter"):
        rv.load("bogie", not_a_field=1.0)
    with pytest.raises(ValueError, match="Unknown vehicle"):
        rv.load("no-such-vehicle")


@pytest.mark.parametrize(
    "override, message",
    [
        ({"mass": -1.0}, r"params\.vehicle\.mass must be > 0"),
        ({"speed": 0.0}, r"params\.operating\.speed must be > 0"),
        ({"speed": -5.0}, r"params\.operating\.speed must be > 0"),
        ({"k_psi": float("nan")}, r"params\.vehicle\.k_psi is not finite"),
        ({"flange__k": -1.0}, r"params\.vehicle\.flange\.k must be >= 0"),
        ({"mu_n": 0.0}, r"params\.vehicle\.mu_n must be > 0"),
    ],
)
def test_validation_names_the_field(override, message):
    with pytest.raises(ValueError, match=message):
        rv.load("rjx-w1", **override)


def test_validation_in_bogie_and_with_speed():
    with pytest.raises(ValueError, match=r"params\.vehicle\.primary\.half_spacing must be > 0"):
        rv.load("bogie", primary__half_spacing=0.0)
    model = rv.load("bogie")
    with pytest.raises(ValueError, match="operating.speed"):
        model.with_speed(0.0)
    bad = eqx.tree_at(model.speed, model.params, jnp.asarray(-1.0))
    with pytest.raises(ValueError, match="operating.speed"):
        rv.simulate(model, t_span=(0.0, 0.1), params=bad)


def test_bad_type_in_file():
    text = rv.to_toml(rv.load("rjx-w1")).replace("VermeulenJohnsonSaturation", "Nope")
    with pytest.raises(ValueError, match="unknown type 'Nope'"):
        rv.from_toml(text)


@pytest.mark.parametrize("name", ["rjx-w1", "rjx-w1-4500", "bogie", "coach-conical"])
def test_leaves_are_float64_and_strong(name):
    # Models with contact tables also carry the contact package's own settings.
    for leaf in jax.tree.leaves(rv.load(name).params):
        assert leaf.dtype == jnp.float64 and not leaf.weak_type
