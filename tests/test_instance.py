"""Problem-instance schema: round trip and one clear error per malformed field."""

import json

import numpy as np
import pytest

from footstep_opt.instance import InstanceError, ProblemInstance


def _good(instances) -> dict:
    return instances[0].to_dict()


def test_round_trip(instances, tmp_path):
    inst = instances[0]
    path = tmp_path / "i.json"
    inst.save(path)
    back = ProblemInstance.load(path)
    for name in ("z0", "u_des", "z_des", "sigma_des", "u_min", "u_max", "alpha", "beta"):
        np.testing.assert_array_equal(getattr(back, name), getattr(inst, name))
    assert back.sigma_min == inst.sigma_min and back.horizon == inst.horizon


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("beta"), "missing key(s): 'beta'"),
        (lambda d: d.update(u_des=d["u_des"][:3]), "'u_des' has shape [3, 2], expected [4, 2]"),
        (lambda d: d["z0"].__setitem__(0, float("nan")), "'z0' contains NaN"),
        (lambda d: d.update(sigma_min=9.0, sigma_max=4.0), "'sigma_min' (9.0) is greater"),
        (lambda d: d.update(horizon=0), "'horizon' must be a positive integer"),
        (lambda d: d.update(alpha="x"), "'alpha'"),
        (lambda d: d.update(lam=1.0), "unknown key(s): 'lam'"),
        (lambda d: d.update(sigma_min=0.5), "'sigma_min' must exceed 1"),
        (lambda d: d["u_min"][1].__setitem__(0, 9.0), "'u_min' exceeds 'u_max' at step 2, x"),
    ],
)
def test_malformed_instances_name_the_field(instances, mutate, message):
    d = _good(instances)
    mutate(d)
    with pytest.raises(InstanceError) as err:
        ProblemInstance.from_dict(json.loads(json.dumps(d)))
    assert message in str(err.value)


def test_unreadable_and_invalid_json(tmp_path):
    with pytest.raises(InstanceError, match="cannot read"):
        ProblemInstance.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InstanceError, match="not valid JSON"):
        ProblemInstance.load(bad)


def test_per_step_sigma_bounds(instances):
    d = _good(instances)
    d["sigma_min"] = [4.0, 3.2, 3.2, 3.2]
    inst = ProblemInstance.from_dict(d)
    np.testing.assert_array_equal(inst.sigma_min_k, [4.0, 3.2, 3.2, 3.2])
    assert inst.to_dict()["sigma_min"] == [4.0, 3.2, 3.2, 3.2]
