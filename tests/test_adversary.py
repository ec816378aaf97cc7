"""Issue 25: the adversary who knows the method, sdf_remesh, and attacks calibrated to equal damage."""
from __future__ import annotations

import json

import numpy as np
import pytest

import bench
from attacks import AttackerView, apply_attack, get_attack, validate_attack_params
from watermark.base import Method, get_method
from watermark.errors import MeshmarkError, ParameterError
from watermark.mesh import Mesh, load_mesh


@pytest.fixture(scope="module")
def bunny():
    return load_mesh("pymeshlab:bunny")


def _sphere(subdivisions=4):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return Mesh(np.asarray(s.vertices, dtype=np.float64), np.asarray(s.faces, dtype=np.int64), "sphere")


# -- collusion ------------------------------------------------------------------------------------
@pytest.mark.parametrize("combine", ["mean", "median"])
@pytest.mark.parametrize("k", [2, 4, 8])
def test_collusion_of_identical_copies_is_the_copy(bunny, k, combine):
    method = get_method("cho2007_mean")
    copy = bunny.with_vertices(bunny.vertices + 1e-4 * np.sin(np.arange(bunny.n_vertices))[:, None])
    view = AttackerView(method, method.validate({}), tuple(range(100, 116)), "alpha",
                        buyer_copy=lambda key: copy, original_vertices=bunny.n_vertices)
    out = apply_attack("collusion", copy, 0, attacker=view, k=k, combine=combine)
    assert np.array_equal(out.vertices, copy.vertices)
    assert np.array_equal(out.faces, copy.faces)


def test_collusion_of_two_copies_is_their_midpoint(bunny):
    method = get_method("cho2007_mean")
    params = method.validate({"n_bits": 16})
    owner, _ = method.embed(bunny, 1, **params)
    other = method.embed(bunny, 2, **params)[0]
    view = AttackerView(method, params, (2, 3), "alpha", buyer_copy=lambda key: method.embed(bunny, key, **params)[0],
                        original_vertices=bunny.n_vertices)
    out = apply_attack("collusion", owner, 0, attacker=view, k=2)
    np.testing.assert_allclose(out.vertices, 0.5 * (owner.vertices + other.vertices), rtol=0, atol=1e-15)


class _Subdividing(Method):
    """A method that changes the vertex count (midpoint subdivision, then nothing): collusion's refusal."""

    name = "_test_subdividing"

    def embed(self, mesh, key, payload=None, **params):
        return apply_attack("subdivide_midpoint", mesh, 0), {"method": self.name, "key": key, "payload": None,
                                                              "params": {}}


def test_collusion_refuses_a_method_that_changes_the_vertex_count(bunny):
    m = _Subdividing()
    tested = m.embed(bunny, 1)[0]
    view = AttackerView(m, {}, (5, 6), "alpha", buyer_copy=lambda key: m.embed(bunny, key)[0],
                        original_vertices=bunny.n_vertices)
    with pytest.raises(MeshmarkError, match=r"does not keep the vertices .*refused") as err:
        apply_attack("collusion", tested, 0, attacker=view, k=2)
    assert "\n" not in str(err.value)


# -- rewatermark ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name, params", [("average_normal", {"n_bits": 16, "capacity": 0.05}),
                                          ("cho2007_mean", {"n_bits": 32})])
def test_rewatermark_with_the_owners_key_and_payload_reads_ber_0(bunny, name, params):
    method = get_method(name)
    p = method.validate(params)
    key = 77
    watermarked, record = method.embed(bunny, key, **p)
    # the attacker's key is the owner's: the payload the attack derives from it is the owner's too
    view = AttackerView(method, p, (key,), "alpha")
    again = apply_attack("rewatermark", watermarked, 0, attacker=view)
    assert method.extract(again, record, bunny).ber == 0.0


def test_rewatermark_with_another_key_moves_the_mesh(bunny):
    method = get_method("average_normal")
    p = method.validate({"n_bits": 16})
    watermarked, _ = method.embed(bunny, 1, **p)
    out = apply_attack("rewatermark", watermarked, 0, attacker=AttackerView(method, p, (2,), "alpha"))
    assert out.n_vertices == watermarked.n_vertices and not np.array_equal(out.vertices, watermarked.vertices)


# -- estimate_remove ------------------------------------------------------------------------------
def test_estimate_remove_brings_cho_bins_back_to_their_unmarked_moment(bunny):
    from watermark.cho2007 import norm_bins

    method = get_method("cho2007_mean")
    p = method.validate({"n_bits": 32})
    watermarked, _ = method.embed(bunny, 3, **p)
    before = method.bin_moments(norm_bins(watermarked.vertices, 32)) - method.reference
    assert np.abs(before).min() >= p["alpha"] * 0.99  # every bin shifted by at least alpha
    out = apply_attack("estimate_remove", watermarked, 0, attacker=AttackerView(method, p, (9,), "alpha"))
    after = method.bin_moments(norm_bins(out.vertices, 32)) - method.reference
    assert np.abs(after).max() < 0.2 * p["alpha"]


def test_a_method_aware_attack_needs_the_view_and_cannot_be_chained(bunny):
    with pytest.raises(ParameterError, match="knows the watermarking method"):
        apply_attack("rewatermark", bunny, 0)
    with pytest.raises(ParameterError, match="cannot be a chain step"):
        validate_attack_params("chain", {"steps": [{"attack": "collusion", "k": 2}]})
    assert get_attack("collusion").knows == "method" and get_attack("noise_uniform").knows == "nothing"


# -- what an attack receives, through a real sweep -------------------------------------------------
RECORDER = '''
import json
import numpy as np
from attacks.registry import attack
from watermark.params import Param

def _plain(x, depth=0):
    """Everything reachable from x, as JSON-able values (mesh arrays by shape)."""
    if depth > 4:
        return repr(type(x))
    if isinstance(x, dict):
        return {str(k): _plain(v, depth + 1) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v, depth + 1) for v in x]
    if isinstance(x, np.ndarray):
        return {"array": list(x.shape)}
    if isinstance(x, (bool, int, float, str)) or x is None:
        return x
    if callable(x) and getattr(x, "__closure__", None):
        return {"callable": [_plain(c.cell_contents, depth + 1) for c in x.__closure__]}
    if hasattr(x, "__dict__") or hasattr(x, "__dataclass_fields__"):
        fields = getattr(x, "__dataclass_fields__", None)
        d = {f: getattr(x, f) for f in fields} if fields else vars(x)
        return {"type": type(x).__name__, **{k: _plain(v, depth + 1) for k, v in d.items()}}
    return repr(type(x))

@attack("_record_view", params=(Param("path", "str", "", "where to log what the attack received"),), family="adversary", knows="method")
def record_view(mesh, rng, attacker, path):
    with open(path, "a") as fh:
        fh.write(json.dumps({"args": [_plain(mesh), _plain(attacker)], "path": path}) + "\\n")
    return mesh
'''


def _ints(x):
    if isinstance(x, bool):
        return []
    if isinstance(x, int):
        return [x]
    if isinstance(x, dict):
        return [i for v in x.values() for i in _ints(v)]
    if isinstance(x, list):
        return [i for v in x for i in _ints(v)]
    return []


def _dicts(x):
    if isinstance(x, dict):
        return [x] + [d for v in x.values() for d in _dicts(v)]
    if isinstance(x, list):
        return [d for v in x for d in _dicts(v)]
    return []


def test_a_method_aware_attack_never_sees_the_owners_key_record_or_payload(tmp_path):
    plugin = tmp_path / "recorder.py"
    plugin.write_text(RECORDER)
    log = tmp_path / "seen.jsonl"
    keys = [12345, 67890]
    config = {"name": "recorder", "plugins": [str(plugin)], "models": ["pymeshlab:bunny"], "seed": 3,
              "methods": [{"name": "average_normal", "params": {"n_bits": 16},
                           "calibrate": {"metric": "mrms", "target": 0.0002}}],
              "keys": keys, "attacks": [{"name": "_record_view", "levels": {"path": str(log)}}],
              "metrics": ["mrms"], "attack_metrics": [], "plots": False,
              "null_runs": {"unwatermarked": True, "wrong_keys": 1}}
    from attacks.registry import ATTACKS

    try:
        df = bench.run_sweep(config, out=tmp_path / "run", jobs=1)
    finally:  # the plugin registered its attack in this process: later tests list the registry
        ATTACKS.pop("_record_view", None)
    assert (df["status"] == "ok").all(), df["error"].dropna().tolist()
    seen = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(seen) == 2 * len(keys)  # the h1 and h0_unwatermarked attack of each key
    method = get_method("average_normal")
    for entry, key in zip(seen, [k for k in keys for _ in range(2)]):
        view = entry["args"][1]
        assert view["type"] == "AttackerView"
        assert set(view) == {"type", "method", "params", "keys", "strength_param", "buyer_copy", "original_vertices"}
        # the owner's key is nowhere in what the attack received (keys, params, closures)
        assert key not in _ints(entry) and not set(keys) & set(_ints(entry))
        assert len(set(view["keys"])) == len(view["keys"]) == 16
        # no record, no payload: no dict with the record contract's keys, no 'payload' anywhere
        assert not [d for d in _dicts(entry) if {"key", "payload"} & set(d)]
        # the parameters are the owner's setting with the calibrated strength put in
        h1 = df[(df["key"] == key) & (df["hypothesis"] == "h1")].iloc[0]
        assert view["params"] == dict(method.validate({"n_bits": 16}), alpha=pytest.approx(h1["strength"], rel=1e-15))
        assert view["strength_param"] == "alpha"


# -- equal damage ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_calibrated_attack_lands_within_2_percent_of_its_target(tmp_path):
    targets = [0.0003, 0.001]
    config = {"name": "damage", "models": ["pymeshlab:bunny"], "seed": 1,
              "methods": [{"name": "cho2007_mean", "params": {"n_bits": 16}}], "keys": 1,
              "attacks": [{"name": "noise_uniform", "calibrate": {"metric": "mrms", "target": targets}},
                          {"name": "smooth_laplacian", "levels": {"iterations": 5},
                           "calibrate": {"metric": "mrms", "target": 0.0003, "param": "lambda_"}},
                          {"name": "estimate_remove", "calibrate": {"metric": "mrms", "target": 0.0005, "param": "gain"}}],
              "metrics": ["mrms"], "attack_metrics": ["mrms"], "plots": False}
    df = bench.run_sweep(config, out=tmp_path / "run", jobs=1)
    assert (df["status"] == "ok").all(), df["error"].dropna().tolist()
    assert len(df) == 4
    np.testing.assert_allclose(df["attack_calib_target"], targets + [0.0003, 0.0005])
    # attack_mrms is measured by the sweep's own metric step, after and apart from the search
    assert (np.abs(df["attack_mrms"] / df["attack_calib_target"] - 1) <= 0.02).all()
    np.testing.assert_allclose(df["attack_calib_reached"], df["attack_mrms"], rtol=1e-12)
    noise = df[df["attack"] == "noise_uniform"]
    # noise distortion is proportional to the amplitude: the two strengths in the targets' ratio
    ratio = noise["attack_strength"].iloc[1] / noise["attack_strength"].iloc[0]
    assert ratio == pytest.approx(targets[1] / targets[0], rel=0.05)
    assert [json.loads(lv)["calibrate"] for lv in noise["level"]] == ["mrms=0.0003", "mrms=0.001"]
    # the report's equal-damage table: one row per calibrated attack and target, the cells' BER
    import pandas as pd

    table = pd.read_csv(tmp_path / "run" / "equal_damage.csv")
    assert list(table["attack"]) == ["estimate_remove", "noise_uniform", "noise_uniform", "smooth_laplacian"]
    by = {(a, round(t, 6)): b for a, t, b in zip(df["attack"], 100 * df["attack_calib_target"], df["ber"])}
    col = [c for c in table.columns if c.endswith("cho2007_mean")][0]
    for a, t, b in zip(table["attack"], table["target d_MRMS %"], table[col]):
        assert b == pytest.approx(by[(a, round(t, 6))])
    # and an offline attack set refuses what needs the watermarked mesh at every step
    from bench.offline import write_attack_set
    from watermark.errors import ConfigError

    with pytest.raises(ConfigError, match="calibrated to a distortion"):
        write_attack_set(config, {"pymeshlab:bunny": "unused.ply"}, tmp_path / "set")


def test_attack_calibration_names_a_float_parameter(tmp_path):
    from watermark.errors import ConfigError

    config = {"name": "bad", "models": ["pymeshlab:bunny"], "methods": [{"name": "cho2007_mean"}],
              "attacks": [{"name": "quantize", "calibrate": {"metric": "mrms", "target": 0.001}}]}
    with pytest.raises(ConfigError, match="quantize has 0 float parameters"):
        bench.run_sweep(config, out=tmp_path / "bad", jobs=1)


# -- sdf_remesh -----------------------------------------------------------------------------------
@pytest.mark.parametrize("resolution", [24, 48])
def test_sdf_remesh_of_a_sphere_stays_within_the_grid_resolution(resolution):
    import igl

    sphere = _sphere()
    out = apply_attack("sdf_remesh", sphere, 0, resolution=resolution)
    cell = 2.0 / resolution
    d2, _, _ = igl.point_mesh_squared_distance(out.vertices, sphere.vertices, sphere.faces)
    assert np.sqrt(d2).max() < 0.5 * cell
    # and the surface is all there: every input vertex is close to the output, a closed genus-0 mesh
    back, _, _ = igl.point_mesh_squared_distance(sphere.vertices, out.vertices, out.faces)
    assert np.sqrt(back).max() < 0.5 * cell
    edges = {tuple(sorted(e)) for f in out.faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert out.n_vertices - len(edges) + out.n_faces == 2
    assert not np.isin(out.vertices, sphere.vertices).all()  # every vertex is new


@pytest.mark.slow
def test_estimate_remove_flips_about_half_of_wang2011_bits_without_the_key(bunny):
    """Half a quantisation step moves a cell moment from one bit's lattice to the other's whatever
    the dither: the attacker shifts a random half of all candidate cells, so about half of the
    owner's bits flip (a binomial(64, 1/2) count: 0.25-0.75 holds with probability > 0.99994)."""
    method = get_method("wang2011_moments")
    p = method.validate({"n_bits": 64, "alpha": 2e-4})
    watermarked, record = method.embed(bunny, 11, **p)
    assert method.extract(watermarked, record).ber == 0
    view = AttackerView(method, p, (9,), "alpha")
    out = apply_attack("estimate_remove", watermarked, 3, attacker=view)
    ber = method.extract(out, record).ber
    assert 0.25 <= ber <= 0.75
    # a quarter of it moves a moment by Delta / 8, which with the embedding's zone (0.1 Delta) stays
    # inside the decision radius Delta / 4: every bit holds
    quarter = apply_attack("estimate_remove", watermarked, 3, attacker=view, gain=0.25)
    assert method.extract(quarter, record).ber == 0


# -- an attack whose damage saturates below the target: a ceiling, not a failure, when asked -------
def _register_bounded_attacks():
    """Two test attacks on a fixed radial displacement (0.1 % of the diagonal; the sphere's normals):
    ``_saturating`` applies the fraction s / (1 + s) of it (its damage never passes a ceiling),
    ``_refusing`` too but fails from s = 10 on (as a method refuses a strength out of its range),
    ``_jump`` a tenth of it below s = 1 and all of it from s = 1 on (a target in the gap is
    jumped over, never reached)."""
    from attacks.registry import attack
    from watermark.params import Param

    strength = (Param("s", "float", 1.0, "strength", low=0.0, low_open=True, high=1e3),)

    def displaced(mesh, fraction):
        radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
        return mesh.with_vertices(mesh.vertices + fraction * 1e-3 * mesh.bbox_diagonal * radial)

    attack("_saturating", params=strength)(lambda mesh, rng, s: displaced(mesh, s / (1 + s)))

    def refusing(mesh, rng, s):
        if s >= 10:
            raise MeshmarkError(f"strength {s} refused")
        return displaced(mesh, s / (1 + s))

    attack("_refusing", params=strength)(refusing)
    attack("_jump", params=strength)(lambda mesh, rng, s: displaced(mesh, 1.0 if s >= 1 else 0.1))


@pytest.fixture
def bounded_attacks():
    from attacks.registry import ATTACKS

    _register_bounded_attacks()
    yield
    ATTACKS.pop("_saturating", None)
    ATTACKS.pop("_jump", None)
    ATTACKS.pop("_refusing", None)


def test_a_saturating_attack_fails_its_target_unless_scored_at_its_ceiling(bounded_attacks):
    from bench.metrics import measure
    from bench.sweep.calibrate import calibrate_attack

    sphere = _sphere(3)
    full = measure(["mrms"], sphere, apply_attack("_saturating", sphere, 0, s=1e3))["mrms"]
    target = 2 * full  # out of reach at any strength
    with pytest.raises(MeshmarkError, match="did not reach 0.*closest"):
        calibrate_attack("_saturating", sphere, 0, {}, "mrms", target, "s")
    c = calibrate_attack("_saturating", sphere, 0, {}, "mrms", target, "s", ceiling=True)
    # the most damaging strength tried: the top of the range, at the attack's full displacement
    assert c.strength == pytest.approx(1e3) and c.target == target
    assert c.reached == pytest.approx(full, rel=1e-12) and c.reached < target
    assert c.reached == pytest.approx(measure(["mrms"], sphere, c.watermarked)["mrms"], rel=1e-12)
    # an attack that fails above some strength: its ceiling is the most it did before failing
    with pytest.raises(MeshmarkError, match="did not reach.*stronger than 10.* fails"):
        calibrate_attack("_refusing", sphere, 0, {}, "mrms", target, "s")
    c = calibrate_attack("_refusing", sphere, 0, {}, "mrms", target, "s", ceiling=True)
    # the search closes in on the failing strength to 1 % (tolerance / 2) and stops there
    assert 10 / 1.01 < c.strength < 10 and c.evaluations < 30
    assert c.reached == pytest.approx(full * c.strength / (1 + c.strength) / (1e3 / 1001), rel=1e-6)
    # a reachable target is unaffected by ceiling: the search lands within 2 %
    c = calibrate_attack("_saturating", sphere, 0, {}, "mrms", full / 2, "s", ceiling=True)
    assert abs(c.reached / (full / 2) - 1) <= 0.02 and c.strength == pytest.approx(1.0, rel=0.1)
    # a target the damage jumps over: an error, or with ceiling the damage just before the jump
    low = measure(["mrms"], sphere, apply_attack("_jump", sphere, 0, s=0.5))["mrms"]
    with pytest.raises(MeshmarkError, match="did not reach"):
        calibrate_attack("_jump", sphere, 0, {}, "mrms", (low * full) ** 0.5, "s")
    c = calibrate_attack("_jump", sphere, 0, {}, "mrms", (low * full) ** 0.5, "s", ceiling=True)
    assert c.reached == low and 0.99 < c.strength < 1


def test_a_sweep_scores_a_saturated_attack_at_its_ceiling_and_the_table_counts_it(bounded_attacks, tmp_path):
    import pandas as pd
    import trimesh

    from bench.metrics import measure

    sphere = _sphere(3)  # made an ellipsoid: Cho 2007 cannot bin a sphere's constant vertex norms
    ellipsoid = sphere.with_vertices(sphere.vertices * [1.0, 0.8, 0.6])
    trimesh.Trimesh(ellipsoid.vertices, ellipsoid.faces, process=False).export(tmp_path / "ellipsoid.ply")
    full = measure(["mrms"], ellipsoid, apply_attack("_saturating", ellipsoid, 0, s=1e3))["mrms"]
    config = {"name": "ceiling", "models": [str(tmp_path / "ellipsoid.ply")], "seed": 3,
              "methods": [{"name": "cho2007_mean", "params": {"n_bits": 8}}], "keys": 1,
              "attacks": [{"name": "_saturating", "calibrate": {"metric": "mrms", "target": [full / 4, 3 * full],
                                                               "ceiling": True}}],
              "metrics": ["mrms"], "attack_metrics": ["mrms"], "plots": False}
    df = bench.run_sweep(config, out=tmp_path / "run", jobs=1)
    assert (df["status"] == "ok").all(), df["error"].dropna().tolist()
    reached = df["attack_calib_reached"] / df["attack_calib_target"]
    assert abs(reached.iloc[0] - 1) <= 0.02 and reached.iloc[1] < 0.4  # the second at the ceiling
    np.testing.assert_allclose(df["attack_calib_reached"], df["attack_mrms"], rtol=1e-12)
    table = pd.read_csv(tmp_path / "run" / "equal_damage.csv")
    assert list(table["cells at ceiling"]) == [0, 1]
    # without ceiling the unreachable cell is an error row naming the search, the other is unchanged
    config["attacks"][0]["calibrate"]["ceiling"] = False
    df2 = bench.run_sweep(config, out=tmp_path / "run2", jobs=1)
    assert list(df2["status"]) == ["ok", "error"]
    assert "did not reach" in df2["error"].iloc[1]
    assert df2["ber"].iloc[0] == df["ber"].iloc[0]
