"""A continuation that is stopped and resumed from its checkpoint gives the same branch."""

import jax.numpy as jnp
import numpy as np
from helpers import fold_field

import railjax as rj


def run(**kw):
    return rj.continue_equilibria(fold_field, jnp.array([-2.0]), {"mu": jnp.array(-1.0)},
                                  lambda p: p["mu"], p_span=(-1.0, 1.0), ds=0.05, ds_max=0.2,
                                  **kw)


def test_interrupted_run_resumes_identically(tmp_path):
    full = run()
    path = tmp_path / "branch.npz"
    calls = {"n": 0}

    def stop_after_ten(state):
        calls["n"] += 1
        return calls["n"] >= 10  # like a killed run: stops mid-branch

    part = run(checkpoint=path, callback=stop_after_ten)
    assert part.result == rj.RESULTS.early_stop and len(part.p) < len(full.p)
    resumed = run(checkpoint=path)
    assert resumed.result == full.result
    np.testing.assert_array_equal(resumed.p, full.p)
    np.testing.assert_array_equal(resumed.y, full.y)
    assert [s.kind for s in resumed.special_points] == [s.kind for s in full.special_points]
    np.testing.assert_array_equal([s.p for s in resumed.special_points],
                                  [s.p for s in full.special_points])
