"""``hri export`` and ``hri bundle inspect|verify``: the versioned ONNX bundle."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, echo, params, workspace
from pipeline.errors import UserError

app = typer.Typer(help="Inspect and verify bundles.", no_args_is_help=True)


def export_cmd(
    models: Path | None = typer.Option(None, "--models", help="Trained models (default: artifacts/models)."),
    model: str | None = typer.Option(None, "--model", help="Which heads go in: mlp (the paper's), svm, rf, cnn or rocket (DG only: a 1-D CNN, "
                                     "MiniRocket), or auto (each kind's winner of hri train --model auto; the default when the models "
                                     "hold that choice, else params.yaml export.model)."),
    version: str | None = typer.Option(None, "--version", help="Semantic version X.Y.Z (default: the newest bundle's, "
                                       "bumped: patch if labels, inputs, layout and features are unchanged, else minor)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Segmentation thresholds to ship "
                                            "(default: the calibration the datasets were segmented with, else params.yaml's dataset.calibration)."),
    sign: Path | None = typer.Option(None, "--sign", help="Sign the bundle with this Ed25519 private key (PEM; hri bundle keygen makes one)."),
    head_kinds: str | None = typer.Option(None, "--heads", help="Which heads go in: sg, dg or sg,dg (default: every kind the datasets hold)."),
) -> None:
    """Write artifacts/bundles/hri-<version>.onnx: the heads (SG and DG, the one kind the
    datasets hold, or those --heads names) in one ONNX graph, with its manifest and the live
    recognizer's length gates fitted to the training blocks.

    Scaling is inside the graph (raw feature vectors in, probabilities out). The manifest
    (metadata_props["hri.manifest"]) holds the labels, layout, feature spec, segmentation
    defaults, training subjects and dataset hashes, the bundle's heads scored on the datasets'
    subjects they were not trained on (hri eval --bundle scores them alike), versions, reference
    outputs and a content hash. Export fails if ONNX Runtime and torch / scikit-learn
    disagree on a held-out sample by more than 1e-5 or in any decision. With --sign the
    bundle carries an Ed25519 signature, which hri deploy --robot kst://… requires.

    After hri train --model auto each kind ships the head its nested leave-subject-out chose
    (SG and DG may differ), and the manifest keeps the choice; --model X ships X instead.

    Example: hri export --model mlp --version 1.0.0 --sign keys/lab.key
    """
    from pipeline.artifacts import dataset_calibration_path, dataset_path, workspace_datasets
    from pipeline.bundle import export
    from pipeline.bundle.signing import key_id, load_private
    from pipeline.evaluation.bundled import describe as describe_evaluation
    from pipeline.fileio import sha256_file
    from pipeline.models import store
    from pipeline.segmentation.store import load_calibration

    ws = workspace()
    key = load_private(sign) if sign else None
    heads, record = store.load(models or ws.artifacts / "models")
    found = export.pick_heads(workspace_datasets(ws), head_kinds)
    default = "auto" if "choice" in record else params().get("export.model")  # the choice of hri train --model auto, if made
    methods = export.head_methods(record, heads, list(found), model or default)
    for kind in found:
        now = sha256_file(dataset_path(ws, kind))
        if record.get("datasets", {}).get(kind) != now:
            raise UserError(f"artifacts/datasets/{kind}.parquet changed since the models were trained; run hri train again")
    held_out, notes = export.held_out(found, record["subjects"])
    calibration = calibration or dataset_calibration_path(ws, next(iter(found.values())), params().get("dataset.calibration"))
    cal = load_calibration(calibration) if calibration else None
    info = export.manifest_info(found, record, cal, sha256_file(calibration) if calibration else None, notes)
    path, manifest = export.write(ws.artifacts / "bundles", {k: heads[(k, m)] for k, m in methods.items()}, held_out, info, version, key,
                                  export.evaluation_samples(found, record["subjects"]))
    for kind, p in manifest["parity"].items():
        console.print(f"{kind.upper()} {methods[kind]}: ONNX Runtime = {'torch' if methods[kind] in store.TORCH else 'the stored ONNX head'} on "
                      f"{p['samples']} held-out samples (max |Δp| {p['max_abs_diff']:.1e}, same decisions)")
    evaluation = manifest["evaluation"]
    if evaluation["heads"]:
        console.print(f"evaluation: {describe_evaluation(evaluation)}", highlight=False)
    else:
        echo(f"hri: warning: {describe_evaluation(evaluation)} (the manifest holds no figure)", err=True)
    if cal is None:
        console.print("no calibration shipped: hri deploy will need --calibration")
    console.print(f"bundle {manifest['version']}, {path.stat().st_size / 1024:.0f} KiB, sha256 {manifest['content_sha256'][:16]}…, "
                  + (f"signed by key {key_id(key.public_key())}" if key else "unsigned"))
    echo(path)


@app.command("inspect")
def inspect_cmd(
    path: Path = typer.Argument(..., help="A bundle file (hri-<version>.onnx)."),
    as_json: bool = typer.Option(False, "--json", help="Print the whole manifest as JSON."),
) -> None:
    """Show what a bundle holds: version, heads, layout, features, segmentation, training, metrics.

    Example: hri bundle inspect artifacts/bundles/hri-1.0.0.onnx
    """
    from pipeline.bundle.gates import describe as describe_gates
    from pipeline.bundle.load import read_manifest
    from pipeline.evaluation.bundled import describe as describe_evaluation
    from pipeline.selection import describe as describe_choice

    m = read_manifest(path)
    if as_json:
        echo(json.dumps(m, indent=2))
        return
    table = Table(show_header=False, title=f"{path}: hri bundle {m['version']} (format {m['format_version']})")
    table.add_column(style="bold")
    table.add_column()
    for kind, h in m["heads"].items():
        table.add_row(f"{kind.upper()} head", f"{h['method']}, {h['n_features']} features -> {len(h['labels'])} classes: "
                      f"{', '.join(h['labels'])}")
    layout = m["layout"]
    table.add_row("layout", f"{layout.get('name')}: {', '.join(layout.get('sites', {}))} at {layout.get('rate_hz')} Hz")
    spec = m["feature_spec"]
    table.add_row("features", f"SG {'+'.join(spec.get('sg', []))}; DG {spec.get('dg')} resampled to eta' = {spec.get('eta')} frames")
    seg = m.get("segmentation", {})
    table.add_row("segmentation", f"w {seg.get('w')}, k_s {seg.get('k_s')}, thresholds "
                  + (f"of {seg.get('calibration')} ({len(seg['thresholds'])} features)" if seg.get("thresholds") else "none (deploy needs --calibration)"))
    table.add_row("gates", describe_gates(m.get("gates")))
    tr = m.get("training", {})
    table.add_row("training", f"subjects {','.join(tr.get('subjects', []))}; datasets "
                  + ", ".join(f"{k} {v[:12]}…" for k, v in tr.get("datasets", {}).items()))
    if tr.get("choice"):
        table.add_row("choice", describe_choice(tr["choice"]))
    if "adaptation" in m:
        a = m["adaptation"]
        table.add_row("adaptation", f"to {a['subject']} from bundle {a['base']['version']} ({a['base']['content_sha256'][:12]}…): "
                      f"{a['method']}, {a['shots']} shots of each gesture from {a['recording']['path']}")
    table.add_row("evaluation", describe_evaluation(m.get("evaluation")))
    table.add_row("parity", ", ".join(f"{k.upper()} {p['max_abs_diff']:.1e} on {p['samples']}" for k, p in m.get("parity", {}).items()))
    table.add_row("producer", ", ".join(f"{k} {v}" for k, v in m.get("producer", {}).items()))
    table.add_row("content sha256", m["content_sha256"])
    console.print(table)


@app.command("verify")
def verify_cmd(
    path: Path = typer.Argument(..., help="A bundle file (hri-<version>.onnx)."),
    trust: list[Path] = typer.Option([], "--trust", help="A trusted public key (PEM; repeatable; default: the workspace's trust/*.pub)."),
) -> None:
    """Check a bundle before use: format version, manifest, content hash, signature, reference
    outputs and their labels reproduced; say whether it is signed, by which key, and whether
    that key is trusted.

    Exit code 0 when all hold (signed or not); otherwise one line saying which failed, and exit code 1.

    Example: hri bundle verify artifacts/bundles/hri-1.0.0.onnx --trust trust/lab.pub
    """
    from pipeline.bundle.load import load
    from pipeline.bundle.signing import describe, trusted_keys

    bundle = load(path)
    diffs = bundle.verify()
    state = describe(bundle.signer, trusted_keys(trust, workspace().trust))
    console.print(f"{path}: ok (hri bundle {bundle.version}, format {bundle.manifest['format_version']}, content hash matches, "
                  "reference outputs reproduced: " + ", ".join(f"{k.upper()} max |Δp| {v:.1e}" for k, v in diffs.items())
                  + f"); {state}", highlight=False, markup=False)


@app.command("keygen")
def keygen_cmd(
    folder: Path = typer.Argument(..., help="Where to write the key pair."),
    name: str = typer.Option("hri-signing", "--name", help="File name stem: <name>.key (private) and <name>.pub."),
) -> None:
    """Make an Ed25519 key pair for signing bundles: FOLDER/<name>.key (PEM PKCS#8, mode 0600;
    keep it off the cell PC) and FOLDER/<name>.pub (PEM; copy it into the cell's
    <workspace>/trust/ or name it with --trust).

    Example: hri bundle keygen keys --name lab
    """
    from pipeline.bundle.signing import key_id, keygen, load_public

    private, public = keygen(folder, name)
    console.print(f"key {key_id(load_public(public))}: private {private} (mode 0600), public {public}", highlight=False, soft_wrap=True)
    echo(public)
