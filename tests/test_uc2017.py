"""UC2017 SG24 import: synthetic HDF5 files of the same structure (and the real one if present)."""

from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import invoke_hri

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.uc2017 import GLOVE_NAMES, features, read_uc2017

REAL = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "uc2017-static" / "dataset" / "SG24_dataset.h5"


def _write(path, predictors=None, target=None, user=None, n_features=29, skip=()):
    """A small file like SG24: users 1 (2 reps per class) and 2 (1 rep), classes 1..3; Target/User (1, n) int8."""
    target = np.array([[1, 1, 2, 2, 3, 3, 1, 2, 3]], np.int8) if target is None else target
    user = np.array([[1, 1, 1, 1, 1, 1, 2, 2, 2]], np.int8) if user is None else user
    n = target.size
    if predictors is None:
        predictors = np.arange(n_features * n, dtype=float).reshape(n_features, n)  # features x samples
    with h5py.File(path, "w") as f:
        for key, value in (("Predictors", predictors), ("Target", target), ("User", user)):
            if key not in skip:
                f[key] = value
    return path


def test_reads_transposed_features_labels_subjects_and_repetitions(tmp_path):
    path = _write(tmp_path / "sg.h5")
    ds = read_uc2017(path)
    assert ds.kind == "sg" and ds.x.shape == (9, 29) and ds.x.dtype == np.float64
    raw = np.arange(29 * 9, dtype=float).reshape(29, 9)
    np.testing.assert_array_equal(ds.x, raw.T)
    assert ds.names[:7] == ("pos.x", "pos.y", "pos.z", "quat.w", "quat.x", "quat.y", "quat.z")
    assert ds.names[7:] == GLOVE_NAMES and len(GLOVE_NAMES) == 22
    assert ds.columns["label"] == ["SG01", "SG01", "SG02", "SG02", "SG03", "SG03", "SG01", "SG02", "SG03"]
    assert ds.columns["subject"] == ["U1"] * 6 + ["U2"] * 3
    assert ds.columns["repetition"] == [1, 2, 1, 2, 1, 2, 1, 1, 1]
    assert ds.columns["recording"] == [str(path)] * 9
    assert len(set(ds.columns["sha256"])) == 1 and len(ds.columns["sha256"][0]) == 64
    assert ds.meta["schema_version"] == datasets.SCHEMA_VERSION and ds.meta["mode"] == "import"
    assert ds.meta["eta"] == 0 and ds.meta["feature_names"] == list(ds.names)
    assert ds.meta["source"] == {"dataset": "UC2017 SG24", "file": "sg.h5", "licence": "MIT", "orientation": "quaternion"}
    assert ds.counts() == {"U1": {"SG01": 2, "SG02": 2, "SG03": 2}, "U2": {"SG01": 1, "SG02": 1, "SG03": 1}}


def test_euler_variant_and_float_labels(tmp_path):
    path = _write(tmp_path / "e.h5", n_features=28, target=np.array([[1.0, 2.0, 24.0]]), user=np.array([[8.0, 8.0, 8.0]]))
    ds = read_uc2017(path)
    assert ds.x.shape == (3, 28) and ds.names[3:6] == ("euler.z", "euler.y", "euler.x")
    assert ds.columns["label"] == ["SG01", "SG02", "SG24"] and ds.columns["subject"] == ["U8"] * 3
    assert ds.meta["source"]["orientation"] == "euler"


def test_samples_by_features_is_accepted(tmp_path):
    raw = np.random.default_rng(0).random((9, 29))
    np.testing.assert_array_equal(read_uc2017(_write(tmp_path / "t.h5", predictors=raw)).x, raw)


def test_write_load_round_trip(tmp_path):
    ds = read_uc2017(_write(tmp_path / "sg.h5"))
    out = datasets.write(ds, tmp_path / "sg.parquet")
    back = datasets.load(out)
    assert back.kind == "sg" and back.names == ds.names and back.meta == ds.meta
    np.testing.assert_array_equal(back.x, ds.x)
    assert back.columns == ds.columns


def test_feature_variants(tmp_path):
    ds = read_uc2017(_write(tmp_path / "sg.h5"))
    assert features(ds, "all").names == ds.names
    assert features(ds, "no-position").names == ds.names[3:]
    g = features(ds, "glove")
    assert g.names == GLOVE_NAMES and g.meta["feature_names"] == list(GLOVE_NAMES) and g.meta["variant"] == "glove"
    np.testing.assert_array_equal(g.x, ds.x[:, 7:])
    e = read_uc2017(_write(tmp_path / "e.h5", n_features=28))
    sc = features(e, "glove+sincos")
    assert sc.x.shape == (9, 28) and sc.names[22:] == ("sin.euler.z", "sin.euler.y", "sin.euler.x",
                                                       "cos.euler.z", "cos.euler.y", "cos.euler.x")
    np.testing.assert_allclose(sc.x[:, 22:25] ** 2 + sc.x[:, 25:] ** 2, 1.0)
    with pytest.raises(UserError, match="unknown UC2017 feature variant"):
        features(ds, "nope")


def test_missing_file(tmp_path):
    with pytest.raises(UserError, match="not found"):
        read_uc2017(tmp_path / "absent.h5")


def test_not_hdf5(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5\n")
    with pytest.raises(UserError, match=r"bad\.h5: not an HDF5 file"):
        read_uc2017(bad)


@pytest.mark.parametrize("key", ["Predictors", "Target", "User"])
def test_missing_key(tmp_path, key):
    with pytest.raises(UserError, match=f"m.h5: no dataset '{key}'") as err:
        read_uc2017(_write(tmp_path / "m.h5", skip=(key,)))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kw, message", [
    ({"predictors": np.zeros((30, 9))}, r"shape \(30, 9\)"),
    ({"predictors": np.zeros((29, 8))}, r"shape \(29, 8\)"),
    ({"predictors": np.zeros(29 * 9)}, "2-d numeric"),
    ({"user": np.ones((1, 8), np.int8)}, "'Target' has 9 values but 'User' has 8"),
    ({"target": np.array([[1, 2, 0, 1, 1, 1, 1, 1, 1]])}, "'Target' must hold whole numbers"),
    ({"predictors": np.full((29, 9), np.nan)}, "NaN"),
])
def test_bad_shapes_and_values(tmp_path, kw, message):
    with pytest.raises(UserError, match=message) as err:
        read_uc2017(_write(tmp_path / "s.h5", **kw))
    assert "s.h5" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.skipif(not REAL.is_file(), reason="the UC2017 data set is not here")
def test_real_file():
    ds = read_uc2017(REAL)
    assert ds.x.shape == (2400, 29)
    counts = ds.counts()
    assert [sum(counts[f"U{u}"].values()) for u in range(1, 9)] == [600, 600, 360, 240, 240, 120, 120, 120]
    assert all(len(c) == 24 for c in counts.values())
    assert max(ds.columns["repetition"]) == 25
    q = ds.x[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert (q[:, 0] >= 0).all()  # scalar first, already in the w >= 0 hemisphere
    assert ds.x[:, 7:].min() >= 0 and ds.x[:, 7:].max() <= 255


def test_import_then_leave_one_user_out_through_the_cli(tmp_path):
    """An SG-only workspace: hri eval works on it; hri export says why it can't bundle it."""
    rng = np.random.default_rng(0)
    users, classes, reps = 3, 4, 6
    target = np.repeat(np.tile(np.arange(1, classes + 1), users), reps)
    user = np.repeat(np.arange(1, users + 1), classes * reps)
    x = rng.normal(size=(len(target), 29))
    x[:, 7:] = 60 * target[:, None] + 5 * rng.normal(size=(len(target), 22))  # hand shape gives the class
    path = _write(tmp_path / "sg.h5", x.T, target[None, :].astype(np.int8), user[None, :].astype(np.int8))
    code, out, err = invoke_hri("--workspace", tmp_path, "dataset", "import", path, "--variant", "glove", cwd=tmp_path)
    assert code == 0 and "72 samples x 22 features of 3 subjects" in out, err
    code, out, err = invoke_hri("--workspace", tmp_path, "eval", "--leave-subject-out", "--baselines", cwd=tmp_path)
    assert code == 0, err
    import json

    result = json.loads((tmp_path / "artifacts" / "reports" / "eval-loso.json").read_text())
    assert set(result["cells"]) == {"sg"} and set(result["cells"]["sg"]) == {"mlp", "svm", "rf"}
    assert all(c["accuracy"] == 1.0 for c in result["cells"]["sg"]["rf"].values())
    code, _, err = invoke_hri("--workspace", tmp_path, "train", "--model", "svm", "--subjects", "U1,U2,U3", cwd=tmp_path)
    assert code == 0, err
    code, _, err = invoke_hri("--workspace", tmp_path, "export", "--model", "svm", cwd=tmp_path)
    assert code != 0 and "imported as feature vectors" in err and "Traceback" not in err


def test_import_moves_an_earlier_dataset_of_the_other_kind_aside(tmp_path):
    (tmp_path / "artifacts" / "datasets").mkdir(parents=True)
    (tmp_path / "artifacts" / "datasets" / "dg.parquet").write_bytes(b"from an earlier build")
    code, out, err = invoke_hri("--workspace", tmp_path, "dataset", "import", _write(tmp_path / "sg.h5"), cwd=tmp_path)
    assert code == 0, err
    assert "moved artifacts/datasets/dg.parquet aside, not made by this run" in " ".join(out.split())
    assert not (tmp_path / "artifacts" / "datasets" / "dg.parquet").exists()
    [kept] = (tmp_path / "artifacts" / "previous").glob("*-dataset-import/datasets/dg.parquet")
    assert kept.read_bytes() == b"from an earlier build"
