"""Fault injection (issue 18, points 3, 12 and 9's bundle parts): bundles are authenticated, are
one file, have a schema-checked manifest, and a graph ONNX Runtime cannot run is one line.

- The repro of point 3: labels SG4 and SG1 swapped and the content hash recomputed. Verification
  catches it (the reference outputs name the labels they decide), and a signed bundle changed in
  any part the runtime uses (labels, thresholds, weights, graph) no longer verifies, anywhere.
- A real robot (kst://) runs only a bundle signed by a trusted key, unless --allow-unsigned;
  sim and dry run an unsigned one with a one-line warning. The check comes before the robot
  link opens, so the CLI is tested in-process against a fake KST server that sees no connection.
- External data (point 12), crafted manifests and graphs that ONNX Runtime cannot run or that
  would allocate 16 GiB (point 9): one line naming the bundle, no traceback, nothing allocated.
"""

import json
import resource
import stat
import time
from pathlib import Path

import numpy as np
import onnx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onnx import helper, numpy_helper

pytestmark = pytest.mark.faults

from conftest import ROOT, invoke_hri  # noqa: E402
from fake_kst import FakeKstServer  # noqa: E402

from pipeline.bundle import graphcheck, signing  # noqa: E402
from pipeline.bundle import manifest as mf  # noqa: E402
from pipeline.bundle.load import load, read_manifest  # noqa: E402
from pipeline.errors import UserError  # noqa: E402

BUNDLE = "artifacts/bundles/hri-1.0.0.onnx"
SCRIPT = ROOT / "pipeline" / "data" / "scenarios" / "bring-tool.yaml"


@pytest.fixture(scope="module")
def original(deploy_workspace) -> onnx.ModelProto:
    """The deploy workspace's bundle (unsigned, with the experts' thresholds), parsed once."""
    return onnx.load(deploy_workspace / BUNDLE)


@pytest.fixture(scope="module")
def keys(tmp_path_factory) -> dict[str, Path]:
    """Two key pairs made by ``hri bundle keygen``: the lab's (trusted) and a stranger's."""
    folder = tmp_path_factory.mktemp("keys")
    for name in ("lab", "stranger"):
        code, out, err = invoke_hri("bundle", "keygen", folder, "--name", name)
        assert code == 0, err
    return {p.name: p for p in folder.iterdir()}


def _copy(model: onnx.ModelProto) -> onnx.ModelProto:
    out = onnx.ModelProto()
    out.CopyFrom(model)
    return out


def _manifest(model: onnx.ModelProto) -> dict:
    return json.loads(next(p.value for p in model.metadata_props if p.key == mf.KEY))


def _set_manifest(model: onnx.ModelProto, text: str) -> None:
    next(p for p in model.metadata_props if p.key == mf.KEY).value = text


def _rehash(model: onnx.ModelProto, manifest: dict | None = None) -> onnx.ModelProto:
    """``model`` with ``manifest`` (default: its own) and a content hash that matches again, as
    anyone can compute it: the repro's attacker."""
    m = {**(manifest or _manifest(model)), mf.HASH_FIELD: ""}
    _set_manifest(model, mf.canonical(m))
    _set_manifest(model, mf.canonical({**m, mf.HASH_FIELD: mf.content_hash(model)}))
    return model


def _save(model: onnx.ModelProto, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(model.SerializeToString())
    return path


def _swap_labels(m: dict) -> None:
    labels = m["heads"]["sg"]["labels"]
    i, j = labels.index("SG4"), labels.index("SG1")
    labels[i], labels[j] = labels[j], labels[i]


def _one_line(code: int, err: str, *needles: str) -> None:
    assert code == 1 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and len(err) < 600, err[:2000]
    for needle in needles:
        assert needle in err, err


def _deploy(bundle: Path, robot: str, *extra: str, cwd: Path) -> tuple[int, str, str]:
    return invoke_hri("deploy", bundle, "--script", SCRIPT, "--robot", robot, "--screen", "none", "--speech", "none",
                      "--log", cwd / "transcript.jsonl", *extra, cwd=cwd)


def _refused_before_the_robot(bundle: Path, cwd: Path, *needles: str, extra: tuple[str, ...] = ()) -> None:
    """``hri deploy`` with a kst:// robot: one line, and the robot never contacted, nothing written."""
    with FakeKstServer() as robot:
        code, out, err = _deploy(bundle, f"kst://127.0.0.1:{robot.port}", *extra, cwd=cwd)
        time.sleep(0.05)
        connections = robot.connections
    _one_line(code, err, *needles)
    assert connections == 0 and out == ""
    assert not (cwd / "transcript.jsonl").exists()


# -- point 3: the label swap, signatures, admission ---------------------------------------------

def test_the_label_swap_with_its_hash_recomputed_is_refused(original, tmp_path):
    model = _copy(original)
    m = _manifest(model)
    _swap_labels(m)
    swapped = _save(_rehash(model, m), tmp_path / "ws" / BUNDLE)
    bundle = load(swapped)  # the hash is consistent again: only the reference outputs can tell
    with pytest.raises(UserError, match="decides SG1 where export decided SG4"):
        bundle.verify()
    code, _, err = invoke_hri("bundle", "verify", swapped)
    _one_line(code, err, "labels were changed after export", "hri-1.0.0.onnx")
    _refused_before_the_robot(swapped, tmp_path / "ws", "labels were changed after export", extra=("--allow-unsigned",))


def test_keygen_writes_a_private_key_only_its_owner_reads(keys, tmp_path):
    assert stat.S_IMODE(keys["lab.key"].stat().st_mode) == 0o600
    assert keys["lab.pub"].read_text().startswith("-----BEGIN PUBLIC KEY-----")
    assert signing.key_id(signing.load_private(keys["lab.key"]).public_key()) == signing.key_id(signing.load_public(keys["lab.pub"]))
    assert not [p for p in keys["lab.key"].parent.iterdir() if p.name.startswith(".")]  # no temporary left
    before = keys["lab.key"].read_bytes()
    code, _, err = invoke_hri("bundle", "keygen", keys["lab.key"].parent, "--name", "lab")
    _one_line(code, err, "exists")
    assert keys["lab.key"].read_bytes() == before
    for bad in ("../up", ".hidden", ""):
        code, _, err = invoke_hri("bundle", "keygen", tmp_path, "--name", bad)
        _one_line(code, err, "key name")
    for path, needle in [(keys["lab.pub"], "not an unencrypted PEM private key"), (tmp_path / "none.key", "No such file")]:
        code, _, err = invoke_hri("export", "--sign", path, cwd=tmp_path)
        _one_line(code, err, needle)


def test_export_signs_and_verify_names_the_key(deploy_workspace, keys, tmp_path):
    import shutil

    ws = Path(shutil.copytree(deploy_workspace, tmp_path / "ws"))
    lab = signing.key_id(signing.load_public(keys["lab.pub"]))
    code, out, err = invoke_hri("export", "--sign", keys["lab.key"], cwd=ws)
    assert code == 0 and f"signed by key {lab}" in out, err
    signed = ws / out.strip().splitlines()[-1]
    assert load(signed).signer == lab and read_manifest(signed)["heads"] == read_manifest(ws / BUNDLE)["heads"]
    code, out, err = invoke_hri("bundle", "verify", signed, cwd=ws)
    assert code == 0 and f"signed by key {lab}, which is not among the trusted keys" in out, err
    code, out, err = invoke_hri("bundle", "verify", signed, "--trust", keys["lab.pub"], cwd=ws)
    assert code == 0 and f"signed by trusted key {lab}" in out, err
    (ws / "trust").mkdir()
    shutil.copy(keys["lab.pub"], ws / "trust" / "lab.pub")  # the workspace's trust folder
    code, out, err = invoke_hri("bundle", "verify", signed, cwd=ws)
    assert code == 0 and f"signed by trusted key {lab} ({Path('trust/lab.pub')})" in out, err
    code, out, err = invoke_hri("bundle", "verify", ws / BUNDLE, cwd=ws)
    assert code == 0 and out.strip().endswith("unsigned"), out


def _labels(m: dict) -> None:
    _swap_labels(m)
    for kind in ("sg",):  # the attacker fixes the reference outputs too: only the signature can tell
        m["reference"][kind]["labels"] = ["SG4" if x == "SG1" else "SG1" if x == "SG4" else x for x in m["reference"][kind]["labels"]]


def _thresholds(m: dict) -> None:
    seg = m["segmentation"]["thresholds"]
    seg[next(iter(seg))] *= 10


def _weights(model: onnx.ModelProto) -> None:
    init = max(model.graph.initializer, key=lambda t: len(t.raw_data))
    array = numpy_helper.to_array(init).copy()
    array.flat[0] += 1.0
    init.CopyFrom(numpy_helper.from_array(array, init.name))


def _graph(model: onnx.ModelProto) -> None:
    model.graph.node[-1].name += "-edited"


@pytest.mark.parametrize("change", [_labels, _thresholds, _weights, _graph], ids=lambda f: f.__name__.strip("_"))
def test_a_signed_bundle_changed_after_signing_is_refused_everywhere(original, keys, tmp_path, change):
    model = _copy(original)
    signing.sign(model, signing.load_private(keys["lab.key"]))
    m = _manifest(model)
    if change in (_labels, _thresholds):
        change(m)
    else:
        change(model)
    tampered = _save(_rehash(model, m), tmp_path / "ws" / BUNDLE)  # the hash is right again, the signature kept
    with pytest.raises(UserError, match="does not verify: the bundle was changed after it was signed"):
        load(tampered)
    code, _, err = invoke_hri("bundle", "verify", tampered, "--trust", keys["lab.pub"])
    _one_line(code, err, "does not verify")
    code, _, err = _deploy(tampered, "dry", "--allow-unsigned", cwd=tmp_path / "ws")  # not even in a dry run
    _one_line(code, err, "does not verify")
    assert not (tmp_path / "ws" / "transcript.jsonl").exists()


@pytest.mark.parametrize("signature", [
    "not json", json.dumps({"algorithm": "rsa"}), json.dumps({"algorithm": "ed25519", "public_key": "!!", "signature": ""}),
    json.dumps({"algorithm": "ed25519", "public_key": "AAAA", "signature": "AAAA"}), "[" * 100_000, "x" * 2_000_000,
], ids=["text", "rsa", "base64", "short-key", "nested", "huge"])
def test_a_malformed_signature_is_one_line(original, tmp_path, signature):
    model = _copy(original)
    model.metadata_props.add(key=mf.SIGNATURE_KEY, value=signature)
    path = _save(model, tmp_path / "bad.onnx")
    code, _, err = invoke_hri("bundle", "verify", path)
    _one_line(code, err, "bad.onnx: the signature is malformed")


def test_a_flipped_signature_byte_does_not_verify(original, keys, tmp_path):
    import base64

    model = _copy(original)
    signing.sign(model, signing.load_private(keys["lab.key"]))
    prop = next(p for p in model.metadata_props if p.key == mf.SIGNATURE_KEY)
    entry = json.loads(prop.value)
    raw = bytearray(base64.b64decode(entry["signature"]))
    raw[7] ^= 1
    prop.value = mf.canonical({**entry, "signature": base64.b64encode(bytes(raw)).decode()})
    path = _save(model, tmp_path / "flipped.onnx")
    with pytest.raises(UserError, match="does not verify"):
        load(path)


def test_admission_follows_the_robot_and_the_trust(original, keys, tmp_path):
    lab, stranger = (signing.key_id(signing.load_public(keys[f"{n}.pub"])) for n in ("lab", "stranger"))
    trusted = signing.trusted_keys([keys["lab.pub"]], tmp_path / "no-trust-folder")
    assert trusted == {lab: keys["lab.pub"]}
    assert signing.admit("b", lab, trusted, real_robot=True, allow_unsigned=False).warning is None
    for who, state in ((None, "unsigned"), (stranger, f"signed by key {stranger}, which is not among the trusted keys")):
        with pytest.raises(UserError, match=f"b is {state}: a real robot runs only bundles signed by a trusted key"):
            signing.admit("b", who, trusted, real_robot=True, allow_unsigned=False)
        assert "because of --allow-unsigned" in signing.admit("b", who, trusted, True, True).warning
        assert "because of a simulated or dry robot" in signing.admit("b", who, trusted, False, False).warning
    bad = tmp_path / "bad.pub"
    bad.write_text("-----BEGIN PUBLIC KEY-----\nnope\n-----END PUBLIC KEY-----\n")
    with pytest.raises(UserError, match="trusted key .*bad.pub: not a PEM public key"):
        signing.trusted_keys([bad], tmp_path)


@pytest.mark.parametrize("who", ["unsigned", "stranger"])
def test_a_real_robot_refuses_an_unsigned_or_untrusted_bundle(original, keys, tmp_path, who):
    model = _copy(original)
    if who == "stranger":
        signing.sign(model, signing.load_private(keys["stranger.key"]))
    ws = tmp_path / "ws"
    path = _save(model, ws / BUNDLE)
    (ws / "trust").mkdir()
    (ws / "trust" / "lab.pub").write_bytes(keys["lab.pub"].read_bytes())
    _refused_before_the_robot(path, ws, "a real robot runs only bundles signed by a trusted key", "--allow-unsigned",
                              "unsigned" if who == "unsigned" else "not among the trusted keys")


def test_a_dry_run_takes_an_unsigned_bundle_with_a_one_line_warning(deploy_workspace, tmp_path):
    code, out, err = invoke_hri("deploy", deploy_workspace / BUNDLE, "--robot", "dry", "--screen", "none", "--speech", "none",
                                "--fast", "--duration", "0.5", "--log", tmp_path / "t.jsonl", cwd=tmp_path)
    assert code == 0, err
    assert err.strip().splitlines() == [f"hri: warning: {deploy_workspace / BUNDLE} is unsigned; running it because of a "
                                        "simulated or dry robot"]


# -- point 12: a bundle is one file -----------------------------------------------------------

def _external(tensor: onnx.TensorProto, location: str) -> None:
    tensor.data_location = onnx.TensorProto.EXTERNAL
    tensor.ClearField("raw_data")
    tensor.external_data.add(key="location", value=location)


def _subgraph_with_external_constant(model: onnx.ModelProto) -> None:
    branch = helper.make_graph([helper.make_node("Constant", [], ["k"], value=numpy_helper.from_array(np.zeros(4, np.float32)))],
                               "branch", [], [helper.make_tensor_value_info("k", onnx.TensorProto.FLOAT, [4])])
    _external(branch.node[0].attribute[0].t, "weights.bin")
    model.graph.node.append(helper.make_node("If", ["cond"], ["unused"], then_branch=branch, else_branch=branch))


@pytest.mark.parametrize("where", ["initializer", "subgraph"])
def test_external_data_is_refused(original, tmp_path, where):
    model = _copy(original)
    if where == "initializer":
        init = max(model.graph.initializer, key=lambda t: len(t.raw_data))
        (tmp_path / "weights.bin").write_bytes(init.raw_data)  # what ONNX Runtime would read from the current directory
        _external(init, "weights.bin")
    else:
        _subgraph_with_external_constant(model)
    path = _save(_rehash(model), tmp_path / "ws" / BUNDLE)
    with pytest.raises(UserError, match="keeps its data outside the bundle \\('weights.bin'\\); a bundle is one file"):
        load(path)
    for command in ("verify", "inspect"):
        code, _, err = invoke_hri("bundle", command, path, cwd=tmp_path)
        _one_line(code, err, "external data is refused")
    _refused_before_the_robot(path, tmp_path / "ws", "external data is refused", extra=("--allow-unsigned",))


# -- point 9: crafted manifests ------------------------------------------------------------

def _edit(change):
    """A crafted manifest as a dict: saved with its hash recomputed, so only the schema can tell."""
    def edited(m: dict) -> dict:
        change(m)
        return m
    return edited


def _craft(model: onnx.ModelProto, name: str) -> onnx.ModelProto:
    crafted = CRAFTED[name][0](_manifest(model))
    if isinstance(crafted, dict):
        return _rehash(model, crafted)
    _set_manifest(model, crafted)  # text that canonical JSON cannot be: no hash to recompute
    return model


CRAFTED = {
    "labels-a-string": (_edit(lambda m: m["heads"]["sg"].update(labels="SG1,SG2")), "heads.sg.labels"),
    "heads-a-list": (_edit(lambda m: m.update(heads=[m["heads"]["sg"]])), "heads"),
    "head-nested-wrongly": (_edit(lambda m: m["heads"].update(sg={"sg": m["heads"]["sg"]})), "heads.sg.method"),
    "thresholds-a-list": (_edit(lambda m: m["segmentation"].update(thresholds=[1.0, 2.0])), "segmentation.thresholds"),
    "threshold-a-string": (_edit(lambda m: m["segmentation"]["thresholds"].update(x="1")), "segmentation.thresholds.x"),
    "no-heads": (_edit(lambda m: m.pop("heads")), "heads': missing"),
    "no-reference-labels": (_edit(lambda m: m["reference"]["dg"].pop("labels")), "reference.dg.labels"),
    "n-features-a-string": (_edit(lambda m: m["heads"]["sg"].update(n_features="30")), "heads.sg.n_features"),
    "short-reference-row": (_edit(lambda m: m["reference"]["sg"]["inputs"][2].pop()), "reference.sg.inputs[2]"),
    "unknown-reference-label": (_edit(lambda m: m["reference"]["sg"]["labels"].__setitem__(0, "SG99")), "not among the head's labels"),
    "huge-label": (_edit(lambda m: m["heads"]["sg"]["labels"].__setitem__(0, "S" * 1_000_000)), "heads.sg.labels[0]"),
    "huge-manifest": (_edit(lambda m: m.update(notes="x" * 5 * 2**20)), "at most 4 MiB"),
    "eta-auto": (_edit(lambda m: m["feature_spec"].update(eta="auto")), "feature_spec.eta"),
    "layout-a-string": (_edit(lambda m: m.update(layout="technaid-5")), "manifest layout"),
    "w-negative": (_edit(lambda m: m["segmentation"].update(w=-1)), "segmentation.w"),
    "version-400-digits": (_edit(lambda m: m.update(version="1" * 400)), "'version'"),
    "old-format": (_edit(lambda m: m.update(format_version=1)), "format version 1 is not supported"),
    "input-renamed": (_edit(lambda m: m["heads"]["dg"].update(input="sg_features")), "heads.dg.input"),
    "k-s-infinite": (lambda m: mf.canonical(m).replace('"k_s":3.0', '"k_s":Infinity'), "not in canonical form"),
    "duplicate-key": (lambda m: mf.canonical(m).replace('"heads":', '"heads":{},"heads":', 1), "not in canonical form"),
    "nested-deeply": (lambda m: "[" * 200_000 + "]" * 200_000, "nested too deeply"),
    "nested-deeply-inside": (lambda m: mf.canonical(m)[:-1] + ',"x":' + "[" * 200_000 + "]" * 200_000 + "}", "nested too deeply"),
}


@pytest.mark.parametrize("name", CRAFTED)
def test_a_crafted_manifest_is_one_line(original, tmp_path, name):
    path = _save(_craft(_copy(original), name), tmp_path / "crafted.onnx")
    needle = CRAFTED[name][1]
    with pytest.raises(UserError, match="crafted.onnx"):
        read_manifest(path)
    for command in ("inspect", "verify"):
        code, _, err = invoke_hri("bundle", command, path)
        _one_line(code, err, needle, "crafted.onnx")


def _paths(value, prefix=()):
    """Every path into a manifest (lists by their first item only)."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list) and value:
        yield from _paths(value[0], (*prefix, 0))


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False, allow_infinity=False)
                    | st.text(max_size=30), lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                    max_leaves=10)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_value_anywhere_in_the_manifest_is_read_or_one_line(original, tmp_path, data):
    """A random JSON value at a random place, the hash made right: read, or a UserError; and
    ``bundle inspect`` of what reads shows it without a traceback."""
    model = _copy(original)
    m = _manifest(model)
    path = data.draw(st.sampled_from([p for p in _paths(m) if p]))
    parent = m
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = data.draw(JSON)
    _rehash(model, m)
    try:
        mf.read(model, "fuzzed")
    except UserError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 500, str(exc)[:1000]
        return
    code, _, err = invoke_hri("bundle", "inspect", _save(model, tmp_path / "fuzzed.onnx"))
    assert code == 0 or (code == 1 and len(err.strip().splitlines()) == 1), err


def test_deploy_refuses_a_crafted_manifest_in_one_line(original, tmp_path):
    path = _save(_craft(_copy(original), "thresholds-a-list"), tmp_path / "ws" / BUNDLE)
    _refused_before_the_robot(path, tmp_path / "ws", "segmentation.thresholds")


# -- point 9: graphs that ONNX Runtime cannot run --------------------------------------------

def _feed_into_sg_output(model: onnx.ModelProto, nodes: list, value: str, inits: list) -> onnx.ModelProto:
    """``model`` with the SG output passed through ``Add(output, value)``, ``nodes`` making ``value``."""
    last = next(n for n in model.graph.node if "sg_probabilities" in n.output)
    last.output[list(last.output).index("sg_probabilities")] = "sg_before"
    model.graph.node.extend([*nodes, helper.make_node("Add", ["sg_before", value], ["sg_probabilities"], name="crafted_add")])
    model.graph.initializer.extend(inits)
    return _rehash(model)


def test_a_graph_that_expands_to_16_gib_is_refused_before_anything_is_allocated(original, tmp_path):
    model = _feed_into_sg_output(_copy(original), [
        helper.make_node("Expand", ["zero", "shape"], ["big"], name="expand"),  # 4 x 2^30 float32: 16 GiB
        helper.make_node("ReduceMax", ["big"], ["nothing"], keepdims=0, name="reduce")], "nothing",
        [numpy_helper.from_array(np.zeros((), np.float32), "zero"), numpy_helper.from_array(np.array([4, 2**30], np.int64), "shape")])
    path = _save(model, tmp_path / "big.onnx")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB
    code, _, err = invoke_hri("bundle", "verify", path)
    _one_line(code, err, "big.onnx: the bundle's graph makes 'big' of 16.0 GiB", "refused before ONNX Runtime allocates it")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak < 2**20  # the peak grew by less than 1 GiB


@pytest.mark.parametrize("fault", ["unknown-op", "bad-reshape"])
def test_a_graph_onnx_runtime_fails_on_is_one_line(original, tmp_path, fault, capfd):
    if fault == "unknown-op":  # fails when the session is made
        nodes, needle = [helper.make_node("NoSuchOp", ["sg_before"], ["odd"], name="odd")], "the bundle's graph does not run"
        value, inits = "odd", []
    else:  # fails on the first run: 8 references x 8 classes do not make rows of 7
        nodes = [helper.make_node("Reshape", ["sg_before", "seven"], ["rows"], name="rows"),
                 helper.make_node("ReduceMax", ["rows"], ["odd"], keepdims=0, name="odd")]
        value, inits, needle = "odd", [numpy_helper.from_array(np.array([-1, 7], np.int64), "seven")], "the SG head fails in ONNX Runtime"
    path = _save(_feed_into_sg_output(_copy(original), nodes, value, inits), tmp_path / "odd.onnx")
    code, _, err = invoke_hri("bundle", "verify", path)
    _one_line(code, err, "odd.onnx", needle)
    assert "onnxruntime" not in capfd.readouterr().err  # ONNX Runtime's own log (fd 2) says nothing beside hri's line
    _refused_before_the_robot(path, tmp_path, needle, extra=("--allow-unsigned",))


def test_graphcheck_finds_every_tensor_and_the_largest_value(original):
    model = _copy(original)
    _subgraph_with_external_constant(model)
    assert len(list(graphcheck.tensors(model.graph))) == len(original.graph.initializer) + 2  # both branches' constants
    graphcheck.refuse_huge_values(original, "ok")  # the real heads pass


def test_a_feature_spec_quantity_that_is_not_a_name_is_one_line():
    """Found by the fuzz test above: a list where a quantity's name belongs raised TypeError."""
    from pipeline.features.spec import FeatureSpec

    with pytest.raises(UserError, match="field 'sg'"):
        FeatureSpec.from_dict({"sg": [["acc"]]}, "manifest")
