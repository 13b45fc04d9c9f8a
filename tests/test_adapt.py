"""``hri adapt``: a bundle adapted to a new person from their adapt recording (pipeline.bundle.adapt)."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import invoke_hri, simulate

BUNDLES = Path("artifacts/bundles")


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under artifacts/, by path: what a refused adapt must leave as it was."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted((root / "artifacts").rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def adapted(deploy_workspace, tmp_path_factory):
    """The deploy workspace (MLP bundle 1.0.0 of A, B with the experts' thresholds) with adapt
    recordings of two new people, H and I, and ``hri adapt --subject H --thresholds own`` run once."""
    root = tmp_path_factory.mktemp("adapt") / "ws"
    shutil.copytree(deploy_workspace, root)
    for person in ("H", "I"):
        simulate(root / "recordings" / person / "20260106T090000Z.mcap", person, "adapt")
    base = (root / BUNDLES / "hri-1.0.0.onnx").read_bytes()
    code, out, err = invoke_hri("adapt", "--subject", "H", "--thresholds", "own", cwd=root)
    assert code == 0, err
    return root, base, out


def manifest(path: Path) -> dict:
    from pipeline.bundle.load import read_manifest

    return read_manifest(path)


def test_adapt_writes_a_new_version_naming_the_person_the_base_and_the_shots(adapted):
    from pipeline.fileio import sha256_file

    root, base, out = adapted
    assert out.strip().splitlines()[-1] == str(BUNDLES / "hri-1.0.1.onnx")
    assert (root / BUNDLES / "hri-1.0.0.onnx").read_bytes() == base  # the base is untouched
    m, b = manifest(root / BUNDLES / "hri-1.0.1.onnx"), manifest(root / BUNDLES / "hri-1.0.0.onnx")
    a = m["adaptation"]
    assert (a["subject"], a["shots"], a["method"], a["thresholds"]) == ("H", 5, "weighted refit", "own")
    assert a["base"] == {"version": "1.0.0", "content_sha256": b["content_sha256"]}
    assert a["recording"] == {"path": "recordings/H/20260106T090000Z.mcap",
                              "sha256": sha256_file(root / "recordings/H/20260106T090000Z.mcap")}
    assert a["samples"]["sg"] == {f"SG{i}": 5 for i in range(1, 9)}
    assert a["samples"]["dg"] == {f"DG{i}": 5 for i in range(1, 5)}
    assert m["training"]["subjects"] == ["A", "B", "H"]
    assert m["training"]["datasets"] == b["training"]["datasets"]
    assert {k: h["method"] for k, h in m["heads"].items()} == {k: h["method"] for k, h in b["heads"].items()}
    assert m["parity"]["sg"]["argmax_equal"] and m["parity"]["dg"]["argmax_equal"]


def test_the_adapted_bundle_ships_the_persons_own_thresholds(adapted):
    root, _, _ = adapted
    cal = json.loads((root / "artifacts/calibration/H.json").read_text())
    seg = manifest(root / BUNDLES / "hri-1.0.1.onnx")["segmentation"]
    assert seg["calibration"] == "H"
    assert seg["thresholds"] == cal["thresholds"]
    assert seg["thresholds"] != manifest(root / BUNDLES / "hri-1.0.0.onnx")["segmentation"]["thresholds"]


def test_the_adapted_heads_fit_the_persons_shots(adapted):
    """On H's own samples (cut with H's thresholds) the adapted heads are right at least as often as
    the base, and they are new weights, not the base's."""
    from pipeline.bundle.adapt import cut
    from pipeline.bundle.load import load
    from pipeline.recording.reader import read_recording
    from pipeline.segmentation.store import load_calibration

    root, _, _ = adapted
    old, new = load(root / BUNDLES / "hri-1.0.0.onnx"), load(root / BUNDLES / "hri-1.0.1.onnx")
    cal = load_calibration(root / "artifacts/calibration/H.json")
    own = cut(read_recording(root / "recordings/H/20260106T090000Z.mcap"), new, cal)
    for kind, ds in own.items():
        y = np.asarray(ds.columns["label"])
        right = {}
        for name, bundle in (("base", old), ("adapted", new)):
            p = bundle.sessions[kind].run(None, {f"{kind}_features": ds.x.astype(np.float32)})[0]
            right[name] = float((np.asarray(bundle.labels[kind])[p.argmax(axis=1)] == y).mean())
        assert right["adapted"] >= right["base"], (kind, right)
        assert right["adapted"] >= 0.9, (kind, right)
    assert new.manifest["reference"] != old.manifest["reference"]


def test_the_adapted_bundle_verifies_and_inspect_names_the_adaptation(adapted):
    root, _, _ = adapted
    code, out, err = invoke_hri("bundle", "verify", BUNDLES / "hri-1.0.1.onnx", cwd=root)
    assert code == 0 and ": ok (hri bundle 1.0.1" in out, err
    code, out, err = invoke_hri("bundle", "inspect", BUNDLES / "hri-1.0.1.onnx", cwd=root)
    assert code == 0, err
    assert "adaptation" in out and "to H from bundle 1.0.0" in " ".join(out.split())


def test_the_default_base_is_the_newest_bundle_not_adapted_to_someone(adapted, tmp_path):
    root, _, _ = adapted
    ws = Path(shutil.copytree(root, tmp_path / "ws"))
    code, out, err = invoke_hri("adapt", "--subject", "I", "--shots", "2", cwd=ws)
    assert code == 0, err
    m = manifest(ws / BUNDLES / "hri-1.0.2.onnx")
    a = m["adaptation"]
    assert (a["subject"], a["base"]["version"], a["shots"], a["thresholds"]) == ("I", "1.0.0", 2, "base")
    assert set(a["samples"]["dg"].values()) == {2}
    assert m["training"]["subjects"] == ["A", "B", "I"]
    # by default the base's thresholds travel on, and no calibration of I is written
    assert m["segmentation"] == manifest(ws / BUNDLES / "hri-1.0.0.onnx")["segmentation"]
    assert not (ws / "artifacts/calibration/I.json").exists()


@pytest.mark.parametrize("args, says", [
    (("--subject", "Q"), "subject Q has no recording with"),
    (("--subject", "A"), "A trained"),
    (("--subject", "I", "--bundle", "artifacts/bundles/hri-1.0.1.onnx"), "is adapted to H already"),
    (("--subject", "I", "--bundle", "artifacts/bundles/hri-9.0.0.onnx"), "bundle not found"),
    (("--subject", "I", "--recording", "recordings/H/20260106T090000Z.mcap"), "is a recording of H, not of I"),
    (("--subject", "I", "--recording", "recordings/C/20260105T090000Z.mcap"), "is a recording of C"),
    (("--subject", "I", "--version", "1.0"), "a bundle version is MAJOR.MINOR.PATCH"),
    (("--subject", "I", "--version", "1.0.0"), "hri-1.0.0.onnx exists"),
])
def test_a_mistake_is_one_line_and_changes_nothing(adapted, tmp_path, args, says):
    root, _, _ = adapted
    ws = Path(shutil.copytree(root, tmp_path / "ws"))
    (ws / "recordings" / "Q").mkdir()
    before = snapshot(ws)
    code, out, err = invoke_hri("adapt", *args, cwd=ws)
    assert code == 1 and says in err and len(err.strip().splitlines()) == 1, (code, out, err)
    assert "Traceback" not in err
    assert snapshot(ws) == before


def test_a_recording_without_gestures_names_the_protocol(adapted, tmp_path):
    root, _, _ = adapted
    ws = Path(shutil.copytree(root, tmp_path / "ws"))
    simulate(ws / "recordings" / "J" / "20260106T090000Z.mcap", "J", "calibration")
    code, _, err = invoke_hri("adapt", "--subject", "J", cwd=ws)
    assert code == 1 and "hri record --subject J --protocol adapt" in err, err


def test_datasets_rebuilt_since_the_export_are_refused(adapted, tmp_path):
    root, _, _ = adapted
    ws = Path(shutil.copytree(root, tmp_path / "ws"))
    from pipeline import datasets

    path = ws / "artifacts/datasets/dg.parquet"
    ds = datasets.load(path)
    datasets.write(ds.rows(np.arange(len(ds.x)) > 0), path)
    before = snapshot(ws)
    code, _, err = invoke_hri("adapt", "--subject", "I", cwd=ws)
    assert code == 1 and "is not the DG dataset" in err, err
    assert snapshot(ws) == before


def _dataset(labels: list[str], starts: list[int]):
    from pipeline.datasets import Dataset

    return Dataset("sg", ("f",), np.arange(len(labels), dtype=float)[:, None], {"label": labels, "start_ns": starts}, {})


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["SG1", "SG2", "SG3"]), st.integers(0, 10**9)), min_size=1, max_size=30),
       st.integers(1, 6))
def test_the_shots_are_the_first_k_of_each_gesture_in_time(rows, k):
    from pipeline.bundle.adapt import pick_shots

    labels, starts = [r[0] for r in rows], [r[1] for r in rows]
    picked, counts = pick_shots(_dataset(labels, starts), k, ["SG1", "SG2", "SG3", "none"])
    assert "none" not in counts
    for c in ("SG1", "SG2", "SG3"):
        mine = sorted((starts[i], i) for i in range(len(rows)) if labels[i] == c)
        assert counts[c] == min(k, len(mine))
        assert sorted(i for i in picked if labels[i] == c) == sorted(i for _, i in mine[:k])


def test_a_gesture_the_bundle_does_not_know_is_refused():
    from pipeline.bundle.adapt import pick_shots
    from pipeline.errors import UserError

    with pytest.raises(UserError, match="SG9 are not among the bundle's labels"):
        pick_shots(_dataset(["SG1", "SG9"], [0, 1]), 5, ["SG1", "SG2"])


@settings(max_examples=40, deadline=None)
@given(st.builds(dict, sg_hidden=st.lists(st.integers(1, 99), min_size=1, max_size=3), seed=st.integers(0, 2**31),
                 optimizer=st.sampled_from(["scg", "adam"]), patience=st.integers(1, 50)))
def test_train_params_survive_the_manifest(knobs):
    from pipeline.training import TrainParams

    p = TrainParams(**{**knobs, "sg_hidden": tuple(knobs["sg_hidden"])})
    assert TrainParams.from_record(json.loads(json.dumps(asdict(p))), "m") == p


def test_train_params_of_another_hri_are_refused():
    from pipeline.errors import UserError
    from pipeline.training import TrainParams

    with pytest.raises(UserError, match="dropout"):
        TrainParams.from_record({"seed": 0, "dropout": 0.5}, "hri-1.0.0.onnx: manifest training")


def test_a_malformed_adaptation_record_is_refused(adapted, tmp_path):
    from pipeline.bundle import schema
    from pipeline.errors import UserError

    root, _, _ = adapted
    m = manifest(root / BUNDLES / "hri-1.0.1.onnx")
    m["adaptation"]["base"]["content_sha256"] = "not a hash"
    with pytest.raises(UserError, match="adaptation.base.content_sha256"):
        schema.check(m, "b.onnx", ("sg", "dg"))
