"""``hri adapt``: a bundle adapted to a new person from their five-minute recording."""

from __future__ import annotations

from pathlib import Path

import typer

from cli.common import console, echo, params, progress, say_kept, workspace


def adapt_cmd(
    subject: str = typer.Option(..., "--subject", "-s", help="The new person (their recordings are under recordings/<subject>/)."),
    bundle: Path | None = typer.Option(None, "--bundle", help="The base bundle (default: the highest version in artifacts/bundles "
                                       "not itself adapted to someone). Its datasets must be this workspace's."),
    shots: int = typer.Option(5, "--shots", min=1, help="Samples of each gesture to adapt to: the first k in the recording "
                              "(the adapt protocol records 5)."),
    recording: Path | None = typer.Option(None, "--recording", "-r", help="The person's recording (default: their newest with "
                                          "calibration blocks and gesture steps, as hri record --protocol adapt makes)."),
    thresholds: str = typer.Option("base", "--thresholds", help="Segmentation thresholds to ship and to cut the shots with: base "
                                   "(the base bundle's, measured the better on new simulated people) or own (fitted by the GA on the "
                                   "recording's calibration blocks, written to artifacts/calibration/<subject>.json)."),
    version: str | None = typer.Option(None, "--version", help="The new bundle's version X.Y.Z (default: the newest bundle's, bumped)."),
    sign: Path | None = typer.Option(None, "--sign", help="Sign the new bundle with this Ed25519 private key (PEM)."),
) -> None:
    """Adapt a bundle to a new person: its heads refit with their gestures (and their own thresholds, if asked).

    First record the person: hri record --subject H --protocol adapt (5 min: calibration blocks,
    then 5 repetitions of each gesture). hri adapt then cuts their gestures with the base bundle's
    thresholds (with --thresholds own, with their own, fitted by the GA on the calibration blocks:
    artifacts/calibration/<subject>.json), and refits each of the base bundle's heads, same method
    and knobs, on the samples it was trained on plus the person's first k samples of each gesture
    counted 30 times each. The result is a new bundle version,
    parity-checked and verified like any export, whose manifest names the person, the base bundle,
    the recording and the shots (hri bundle inspect shows them).

    Example: hri adapt --subject H
    Example: hri adapt --subject H --bundle artifacts/bundles/hri-1.0.0.onnx --thresholds own --sign keys/lab.key
    """
    from pipeline.bundle.adapt import adapt
    from pipeline.bundle.signing import load_private
    from pipeline.prepare import motion_params

    key = load_private(sign) if sign else None
    with progress(transient=True) as bar:
        task = bar.add_task("adapt", total=None)
        done = adapt(workspace(), subject, motion_params(params()), bundle, shots, recording, version, key,
                     thresholds=thresholds, on_step=lambda what: bar.update(task, description=what))
    m = done.manifest
    for kind, counts in done.shots.items():
        head = m["heads"][kind]
        taken = ", ".join(f"{label} {n}" for label, n in counts.items() if n < shots) or f"{shots} of each"
        console.print(f"{kind.upper()} {head['method']}: refit with {sum(counts.values())} shots of {subject} ({taken})", highlight=False)
    for kind, labels in done.short.items():
        if labels:
            echo(f"hri: warning: fewer than {shots} {kind.upper()} samples of {', '.join(labels)} were cut from {done.recording}: "
                 "those gestures are adapted to less (record again, or check the thresholds with hri plot segments)", err=True)
    seg = m["segmentation"]
    if done.calibration is None:
        console.print(f"thresholds: the base bundle's ({seg['calibration']}, w {seg['w']})", highlight=False)
    else:
        console.print(f"thresholds of {subject}: {done.calibration} (w {seg['w']}, GA error {seg['calibration_error']:.3f})", highlight=False)
    say_kept(done.calibration_kept)
    console.print(f"bundle {m['version']} adapted to {subject} from {done.base} ({m['adaptation']['base']['version']}); parity "
                  + ", ".join(f"{k.upper()} {p['max_abs_diff']:.1e}" for k, p in m["parity"].items())
                  + ", verified; " + ", ".join(f"{k} {v:.1f} s" for k, v in done.seconds.items()), highlight=False)
    console.print(f"run it: hri deploy {done.path}", highlight=False)
    echo(done.path)
