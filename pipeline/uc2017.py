"""The UC2017 SG24 static-gesture data set (Simão et al., MIT licence) as an hri SG dataset.

The MATLAB/HDF5 files hold ``Predictors`` (features x samples), ``Target`` (class 1..24)
and ``User`` (1..8), 2400 samples. ``SG24_dataset.h5`` has 29 features: tracker position
x, y, z, the orientation quaternion and 22 data-glove values (0-255);
``SG24_dataset_euler.h5`` has 3 Euler angles (degrees) instead of the quaternion (28).

Column order as found by inspecting the files (see :data:`QUAT_NAMES`, :data:`EULER_NAMES`):

- the quaternion is scalar-first (w, x, y, z): the first component is >= 0 in every row
  (the q ~ -q sign already fixed) while the other three take both signs, and with that
  order the Euler file's angles are exactly MATLAB's ``quat2eul(q)`` (intrinsic ZYX,
  columns [z, y, x]) for all samples of users 3-8;
- so the Euler columns are (rotation about z, then y, then x), named euler.z, euler.y, euler.x;
- 840 samples (80 % of user 1's, 60 % of user 2's) have position (0, 0, 0) and a
  rotation about y only: no tracker data. For those the Euler file differs from the
  quaternion by a 180° turn about y. Position and orientation are therefore not
  comparable across users; :func:`features` gives the variants that leave them out.

:func:`read_uc2017` reads one file into a :class:`pipeline.datasets.Dataset` (kind "sg",
labels SG01..SG24, subjects U1..U8); :func:`features` derives a variant of its features.
h5py is an optional dependency, imported only when a file is read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.datasets import SCHEMA_VERSION, Dataset
from pipeline.errors import UserError
from pipeline.fileio import sha256_file

POS_NAMES = ("pos.x", "pos.y", "pos.z")
QUAT_NAMES = ("quat.w", "quat.x", "quat.y", "quat.z")
EULER_NAMES = ("euler.z", "euler.y", "euler.x")
GLOVE_NAMES = tuple(f"glove.{i:02d}" for i in range(1, 23))
LAYOUTS = {29: POS_NAMES + QUAT_NAMES + GLOVE_NAMES, 28: POS_NAMES + EULER_NAMES + GLOVE_NAMES}
KEYS = ("Predictors", "Target", "User")

#: Feature variants of :func:`features`.
VARIANTS = ("all", "no-position", "glove", "glove+sincos")


def _integers(name: str, values: np.ndarray, path: Path) -> np.ndarray:
    """Positive whole numbers as int, or a UserError naming the file and dataset."""
    if values.dtype.kind not in "biuf":
        raise UserError(f"{path}: dataset '{name}' holds {values.dtype}, not numbers")
    v = values.astype(float)
    if not np.isfinite(v).all() or (v != np.round(v)).any() or (v < 1).any():
        raise UserError(f"{path}: dataset '{name}' must hold whole numbers >= 1")
    return v.astype(int)


def read_uc2017(path: str | Path) -> Dataset:
    """The SG dataset of one UC2017 SG24 file (the quaternion or the Euler variant).

    Rows are samples in file order; ``repetition`` numbers a sample within its user and
    class (1-based). ``Predictors`` may be features x samples (as shipped) or samples x
    features; ``Target`` and ``User`` any shape holding one value per sample.
    """
    try:
        import h5py
    except ImportError:
        raise UserError("reading UC2017 files needs h5py (pip install h5py)") from None

    path = Path(path)
    if not path.is_file():
        raise UserError(f"UC2017 file not found: {path}")
    if not h5py.is_hdf5(path):
        raise UserError(f"{path}: not an HDF5 file (expected SG24_dataset.h5 or SG24_dataset_euler.h5)")
    try:
        with h5py.File(path, "r") as f:
            missing = [k for k in KEYS if not isinstance(f.get(k), h5py.Dataset)]
            if missing:
                raise UserError(f"{path}: no dataset {', '.join(repr(k) for k in missing)} "
                                f"(found {', '.join(sorted(f.keys())) or 'nothing'})")
            raw = {k: np.asarray(f[k][()]) for k in KEYS}
    except OSError as exc:
        raise UserError(f"{path}: unreadable HDF5 file ({str(exc).splitlines()[0]})") from None

    target = _integers("Target", raw["Target"], path).reshape(-1)
    user = _integers("User", raw["User"], path).reshape(-1)
    n = target.size
    if user.size != n:
        raise UserError(f"{path}: 'Target' has {n} values but 'User' has {user.size}")
    p = raw["Predictors"]
    if p.dtype.kind not in "biuf" or p.ndim != 2:
        raise UserError(f"{path}: 'Predictors' must be a 2-d numeric array, got shape {p.shape} of {p.dtype}")
    if p.shape[1] == n and p.shape[0] in LAYOUTS:
        x = p.T
    elif p.shape[0] == n and p.shape[1] in LAYOUTS:
        x = p
    else:
        raise UserError(f"{path}: 'Predictors' has shape {p.shape}; expected (29 or 28 features) x {n} samples")
    x = np.ascontiguousarray(x, dtype=np.float64)
    if not np.isfinite(x).all():
        raise UserError(f"{path}: 'Predictors' holds NaN or infinite values")
    if n == 0:
        raise UserError(f"{path}: no samples")

    names = LAYOUTS[x.shape[1]]
    seen: dict[tuple[int, int], int] = {}
    repetition = []
    for u, t in zip(user.tolist(), target.tolist()):
        seen[(u, t)] = seen.get((u, t), 0) + 1
        repetition.append(seen[(u, t)])
    sha = sha256_file(path)
    columns = {"label": [f"SG{t:02d}" for t in target.tolist()], "subject": [f"U{u}" for u in user.tolist()],
               "repetition": repetition, "recording": [str(path)] * n, "sha256": [sha] * n}
    meta = {"schema_version": SCHEMA_VERSION, "kind": "sg", "mode": "import", "eta": 0, "feature_names": list(names),
            "source": {"dataset": "UC2017 SG24", "file": path.name, "licence": "MIT",
                       "orientation": "quaternion" if x.shape[1] == 29 else "euler"}}
    return Dataset("sg", names, x, columns, meta)


def features(ds: Dataset, variant: str = "all") -> Dataset:
    """A copy of ``ds`` (from :func:`read_uc2017`) with the features of ``variant``:

    - ``all``: as read (position, orientation, glove);
    - ``no-position``: without pos.* (absolute position depends on the user and setup,
      and is missing (zeros) for 840 samples of users 1 and 2);
    - ``glove``: the 22 glove values only (hand shape alone, no tracker);
    - ``glove+sincos``: the glove values plus sin and cos of each Euler angle (Euler file),
      or the quaternion's w, x, y, z with w >= 0 (quaternion file): orientation without
      the ±180° wrap or the q ~ -q ambiguity.

    ``meta["feature_names"]`` follows; ``meta["variant"]`` records the choice.
    """
    names = list(ds.names)
    idx = {n: i for i, n in enumerate(names)}
    glove = [idx[n] for n in GLOVE_NAMES if n in idx]
    if len(glove) != len(GLOVE_NAMES):
        raise UserError("not a UC2017 dataset: its features lack glove.01..glove.22")
    if variant == "all":
        cols, x = names, ds.x
    elif variant == "no-position":
        keep = [i for i, n in enumerate(names) if not n.startswith("pos.")]
        cols, x = [names[i] for i in keep], ds.x[:, keep]
    elif variant == "glove":
        cols, x = list(GLOVE_NAMES), ds.x[:, glove]
    elif variant == "glove+sincos":
        if all(n in idx for n in EULER_NAMES):
            rad = np.radians(ds.x[:, [idx[n] for n in EULER_NAMES]])
            extra = np.concatenate([np.sin(rad), np.cos(rad)], axis=1)
            extra_names = [f"sin.{n}" for n in EULER_NAMES] + [f"cos.{n}" for n in EULER_NAMES]
        elif all(n in idx for n in QUAT_NAMES):
            q = ds.x[:, [idx[n] for n in QUAT_NAMES]]
            extra = q * np.where(q[:, :1] < 0, -1.0, 1.0)
            extra_names = list(QUAT_NAMES)
        else:
            raise UserError("glove+sincos needs the Euler angles or the quaternion")
        cols, x = list(GLOVE_NAMES) + extra_names, np.concatenate([ds.x[:, glove], extra], axis=1)
    else:
        raise UserError(f"unknown UC2017 feature variant {variant!r}: use {', '.join(VARIANTS)}")
    meta = ds.meta | {"feature_names": list(cols), "variant": variant}
    return Dataset(ds.kind, tuple(cols), np.ascontiguousarray(x, dtype=np.float64),
                   {k: list(v) for k, v in ds.columns.items()}, meta)
