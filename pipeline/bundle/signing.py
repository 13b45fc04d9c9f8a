"""Ed25519 signatures on bundles: who exported a bundle (origin), on top of the content hash
(integrity against accidents, which anyone can recompute after an edit).

A signed bundle has ``metadata_props["hri.signature"]``: canonical JSON with the signer's raw
public key and an Ed25519 signature of ``PREFIX + content hash``. The content hash covers every
byte of the model but itself and the signature (graph, initializers, the manifest with its
labels, reference outputs and segmentation thresholds), so the signature covers all the
runtime uses. Keys are PEM files: a PKCS#8 private key (``hri bundle keygen``, or
``openssl genpkey -algorithm ed25519``) and a SubjectPublicKeyInfo public key
(``openssl pkey -in KEY -pubout``). A key is named by its id, the first 16 hex digits of the
SHA-256 of its raw 32 bytes.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from pipeline.bundle import manifest as mf
from pipeline.errors import UserError

#: What is signed before the content hash's 32 bytes: no other message of hri's can be a bundle's.
PREFIX = b"hri-bundle-signature-v1\0"
#: Longest key file read.
MAX_KEY_FILE = 16 * 1024
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def key_id(public: Ed25519PublicKey) -> str:
    raw = public.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


def _pem(path: Path, what: str) -> bytes:
    try:
        data = path.read_bytes() if path.stat().st_size <= MAX_KEY_FILE else None
    except OSError as exc:
        raise UserError(f"{what} {path}: {exc.strerror}") from None
    if data is None:
        raise UserError(f"{what} {path}: larger than {MAX_KEY_FILE // 1024} KiB, not a key file")
    return data


def load_private(path: str | Path) -> Ed25519PrivateKey:
    """The Ed25519 private key in the PEM file ``path``; a UserError for anything else."""
    path = Path(path)
    try:
        key = serialization.load_pem_private_key(_pem(path, "signing key"), password=None)
    except (ValueError, TypeError, binascii.Error) as exc:
        raise UserError(f"signing key {path}: not an unencrypted PEM private key ({str(exc).splitlines()[0][:120]})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise UserError(f"signing key {path}: a {type(key).__name__.removeprefix('_')}, not an Ed25519 key")
    return key


def load_public(path: str | Path) -> Ed25519PublicKey:
    """The Ed25519 public key in the PEM file ``path``; a UserError for anything else."""
    path = Path(path)
    try:
        key = serialization.load_pem_public_key(_pem(path, "trusted key"))
    except (ValueError, TypeError, binascii.Error) as exc:
        raise UserError(f"trusted key {path}: not a PEM public key ({str(exc).splitlines()[0][:120]})") from None
    if not isinstance(key, Ed25519PublicKey):
        raise UserError(f"trusted key {path}: a {type(key).__name__.removeprefix('_')}, not an Ed25519 key")
    return key


def keygen(folder: str | Path, name: str) -> tuple[Path, Path]:
    """A new key pair: ``folder/<name>.key`` (private, mode 0600) and ``folder/<name>.pub``.
    Neither may exist; each is written under a temporary name and linked into place."""
    from pipeline.fileio import write_new

    if not _NAME.match(name):
        raise UserError(f"a key name is letters, digits, '_', '-' and '.', at most 64, got {name[:64]!r}")
    folder = Path(folder)
    key = Ed25519PrivateKey.generate()
    private = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    public = key.public_key().public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo)
    for path in (folder / f"{name}.key", folder / f"{name}.pub"):
        if path.exists():
            raise UserError(f"{path} exists; choose another name")

    def secret(tmp: Path) -> None:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as out:
            out.write(private)

    key_path = write_new(folder / f"{name}.key", secret, "name")
    pub_path = write_new(folder / f"{name}.pub", lambda tmp: tmp.write_bytes(public), "name")
    return key_path, pub_path


def sign(model: Any, key: Ed25519PrivateKey) -> None:
    """Add (or replace) ``model``'s signature of its content hash, made with ``key``."""
    from onnx import helper

    digest = bytes.fromhex(mf.content_hash(model))
    raw = key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    value = mf.canonical({"algorithm": "ed25519", "public_key": base64.b64encode(raw).decode(),
                          "signature": base64.b64encode(key.sign(PREFIX + digest)).decode()})
    kept = {p.key: p.value for p in model.metadata_props if p.key != mf.SIGNATURE_KEY}
    helper.set_model_props(model, {**kept, mf.SIGNATURE_KEY: value})


def signer(model: Any, content_hash: str, source: str) -> str | None:
    """The id of the key that signed ``model``, None when unsigned; a UserError when the
    signature is malformed or does not verify (the bundle changed after it was signed)."""
    found = [p.value for p in model.metadata_props if p.key == mf.SIGNATURE_KEY]
    if not found:
        return None
    try:
        if len(found) != 1 or len(found[0]) > 1024:
            raise ValueError("more than one signature" if len(found) != 1 else "too long")
        entry = json.loads(found[0])
        if not isinstance(entry, dict) or entry.get("algorithm") != "ed25519":
            raise ValueError("not an ed25519 signature")
        public = Ed25519PublicKey.from_public_bytes(base64.b64decode(str(entry["public_key"]), validate=True))
        signature = base64.b64decode(str(entry["signature"]), validate=True)
    except (ValueError, KeyError, RecursionError, binascii.Error) as exc:
        raise UserError(f"{source}: the signature is malformed ({str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__}); bundle refused") from None
    try:
        public.verify(signature, PREFIX + bytes.fromhex(content_hash))
    except InvalidSignature:
        raise UserError(f"{source}: the signature of key {key_id(public)} does not verify: the bundle was changed after "
                        "it was signed; bundle refused") from None
    return key_id(public)


def trusted_keys(files: Iterable[str | Path], folder: Path) -> dict[str, Path]:
    """Key id -> file of the public keys in ``files`` and in ``folder/*.pub`` (if it exists)."""
    paths = [Path(f) for f in files] + (sorted(folder.glob("*.pub")) if folder.is_dir() else [])
    return {key_id(load_public(p)): p for p in paths}


@dataclass(frozen=True)
class Admission:
    """Whether a bundle may run: ``warning`` is one line to show the user, or None."""

    signer: str | None
    trusted_by: Path | None
    warning: str | None


def describe(signer_id: str | None, trusted: dict[str, Path]) -> str:
    """The signature's state in words: unsigned, or signed by which key and whether it is trusted."""
    if signer_id is None:
        return "unsigned"
    if signer_id in trusted:
        return f"signed by trusted key {signer_id} ({trusted[signer_id]})"
    return f"signed by key {signer_id}, which is not among the trusted keys"


def admit(source: str, signer_id: str | None, trusted: dict[str, Path], real_robot: bool, allow_unsigned: bool) -> Admission:
    """May a bundle (already loaded, so its signature, if any, verifies) drive the robot?

    A bundle signed by a trusted key runs. An unsigned or untrusted one is refused with a real
    robot unless ``allow_unsigned``; otherwise it runs with a warning."""
    state = describe(signer_id, trusted)
    if signer_id in trusted:
        return Admission(signer_id, trusted[signer_id], None)
    if real_robot and not allow_unsigned:
        raise UserError(f"{source} is {state}: a real robot runs only bundles signed by a trusted key "
                        "(hri export --sign KEY; trust its .pub with --trust FILE or in <workspace>/trust/), "
                        "or pass --allow-unsigned")
    why = "--allow-unsigned" if real_robot else "a simulated or dry robot"
    return Admission(signer_id, None, f"{source} is {state}; running it because of {why}")
