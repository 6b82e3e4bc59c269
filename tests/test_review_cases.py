"""Cases found in review: each once gave a wrong answer or a crash."""

import json
import warnings

import numpy as np
import pytest

from railstab import ModelError, RailstabWarning, RequestError, load_model, modes

from conftest import build, match_eigenvalues


def test_a_tiny_unstable_eigenvalue_is_not_taken_for_a_zero():
    # one lateral dof, creep damping and a weak negative (gravitational) stiffness: p = +k/(2 f22/V)
    raw = {"model": {"name": "w", "speed": 30.0},
           "wheelsets": [{"name": "ws", "mass": 1000.0, "yaw_inertia": 500.0, "spin_inertia": 80.0, "dofs": ["y"],
                          "rolling_radius": 0.45, "half_contact_distance": 0.75, "conicity": 0.1,
                          "creep": {"f11": 1e7, "f22": 1e7}, "gravitational_stiffness": {"lateral": -10.0}}]}
    for speed in (30.0, 3000.0):
        res = modes(build(raw), speed=speed)
        assert res.counts() == {"physical": 2, "zero": 0, "spurious": 0}
        assert res.verdict == "unstable"
        assert res.least_stable.eigenvalue.real == pytest.approx(10.0 * speed / 2e7, rel=1e-3)


@pytest.mark.parametrize("stiffness", [1e12, 1e13, 1e14])
def test_very_stiff_axle_boxes_keep_the_zero_count(stiffness):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        res = modes("paper-18-100", variant="SF", overrides=[("axle_box_stiffness", stiffness),
                                                             ("wheelsets.*.gravitational_stiffness.lateral", -1e5)],
                    speed=2.0)
    assert res.counts()["zero"] == 4
    assert res.verdict == "unstable"


def test_nearly_dependent_constraints_are_dropped_or_warned():
    def model(eps):
        return {"model": {"name": "c", "speed": 1.0},
                "bodies": [{"name": n, "mass": 10.0, "dofs": ["x", "y"]} for n in ("a", "b")],
                "connections": [{"name": f"k{n}", "between": [n, "ground"], "stiffness": {"x": 1e4, "y": 2e4}}
                                for n in ("a", "b")],
                "constraints": [{"name": "c1", "terms": {"a.x": 1.0, "b.x": -1.0}},
                                {"name": "c2", "terms": {"a.x": 1.0, "b.x": -1.0, "a.y": eps}}]}
    for eps in (1e-8, 2e-9):
        with pytest.warns(RailstabWarning, match="redundant constraints"):
            res = modes(build(model(eps)))
        assert res.formulation.rank == 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        ref = modes(build(model(1e-8)), method="nullspace")
        res = modes(build(model(1e-8)))
    pa = np.array([m.eigenvalue for m in res.physical])
    pb = np.array([m.eigenvalue for m in ref.physical])
    assert match_eigenvalues(pa, pb).max() < 1e-8 * np.abs(pb).max()


def test_zero_wheel_transverse_radius_is_a_model_error():
    with pytest.raises(ModelError, match="wheel_transverse_radius"):
        load_model("wheelset", overrides=[("wheelsets.ws.creep", {"hertz": {
            "normal_load": 1e5, "wheel_radius": 0.45, "rail_crown_radius": 0.3, "E": 2.1e11, "poisson": 0.3,
            "wheel_transverse_radius": 0}})])


@pytest.mark.parametrize("value", [10**400, "2**2000 kg"])
def test_numbers_too_large_for_a_float(value):
    with pytest.raises(ModelError, match="finite|too large|cannot read"):
        load_model("wheelset", overrides=[("wheelsets.ws.mass", value)])


def test_set_paths_that_would_do_nothing_are_refused():
    with pytest.raises(ModelError, match="no parameter 'conicty'; did you mean 'conicity'"):
        load_model("paper-18-100", overrides=[("parameters.conicty", 0.3)])
    with pytest.raises(ModelError, match="default variant cannot be overridden"):
        load_model("paper-18-100", overrides=[("model.default_variant", "SF")])


def test_errors_from_set_name_the_override(cli):
    code, _, err = cli("modes", "paper-18-100", "--set", "spring_set_lateral=5 kN")
    assert code == 2 and err.startswith("railstab: error: --set spring_set_lateral (in paper-18-100")
    assert "expected a stiffness (N/m), got '5 kN', a force (N)" in err


def test_check_validates_every_variant(cli, tmp_path):
    text = load_model("wheelset").source  # bundled
    from importlib import resources

    src = resources.files("railstab").joinpath("models/wheelset.toml").read_text()
    p = tmp_path / "m.toml"
    p.write_text(src + '\n[variants.broken]\nset = { "wheelsets.ws.mass" = -1 }\n')
    code, out, err = cli("check", p)
    assert code == 2 and "variant broken" in err and "the mass must be positive" in err
    assert text


def test_extreme_values_are_reported_not_printed_as_garbage(cli, tmp_path):
    for edit in ({"connections.suspension.stiffness.y": 1e300}, {"wheelsets.ws.rolling_radius": 1e-300},
                 {"connections.suspension.stiffness.y": 1e200}):
        (path, value), = edit.items()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RailstabWarning)
            with pytest.raises((ModelError, RequestError), match="out of any physical range"):
                modes("wheelset", overrides=[(path, value)])
    code, _, err = cli("modes", "wheelset", "--speed", "1e-300 m/s")
    assert code == 2 and "speed" in err


def test_an_unstable_mode_is_not_hidden_by_a_neutral_one():
    # an undamped side-frame pair (neutral) and an unstable hunting mode: the verdict is unstable
    res = modes("paper-18-100", variant="SF")
    assert res.verdict == "unstable"
    raw = {"model": {"name": "two", "speed": 1.0},
           "bodies": [{"name": "a", "mass": 1.0, "dofs": ["x"]}, {"name": "b", "mass": 1.0, "dofs": ["x"]}],
           "connections": [{"name": "ka", "between": ["a", "ground"], "stiffness": {"x": 1e6}},
                           {"name": "kb", "between": ["b", "ground"], "stiffness": {"x": 1.0}, "damping": {"x": 1e-3}}]}
    res = modes(build(raw))
    assert res.verdict == "marginal"          # ka has no damping: an undamped pair, exactly neutral
    assert not res.stable


def test_a_body_connected_to_nothing_is_warned_about():
    raw = {"model": {"name": "free"}, "bodies": [{"name": "lonely", "mass": 1.0, "dofs": ["x"]},
                                                 {"name": "held", "mass": 1.0, "dofs": ["x"]}],
           "connections": [{"name": "k", "between": ["held", "ground"], "stiffness": {"x": 1.0}}]}
    with pytest.warns(RailstabWarning, match="'lonely' is connected to nothing"):
        build(raw)


def test_python_api_takes_speeds_with_units():
    a = modes("wheelset", speed="108 km/h")
    b = modes("wheelset", speed=30.0)
    assert a.speed == pytest.approx(30.0)
    assert a.least_stable.eigenvalue == pytest.approx(b.least_stable.eigenvalue)
    assert set(a.shape(1)) == set(a.coordinates)
    from railstab import critical_speed

    by_units = critical_speed("wheelset", "36 km/h", "360 km/h").critical_speed
    assert by_units == pytest.approx(critical_speed("wheelset", 10.0, 100.0).critical_speed, rel=1e-9)


def test_model_without_wheelsets_needs_no_speed(tmp_path, cli):
    p = tmp_path / "mass.toml"
    p.write_text('[[bodies]]\nname = "m"\nmass = 2\ndofs = ["x"]\n[[connections]]\nname = "k"\n'
                 'between = ["m", "ground"]\nstiffness = { x = 8 }\n')
    code, out, err = cli("modes", p, "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["modes"][0]["eigenvalue"][1] == pytest.approx(2.0)


def test_variant_none_gives_the_file_as_written():
    assert load_model("paper-18-100", variant="none").variant is None
    assert load_model("paper-18-100").variant == "SAJ"
