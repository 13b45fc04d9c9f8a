"""The versioned ONNX bundle that leaves the lab for the cell PC.

:mod:`~pipeline.bundle.manifest` (the manifest, its content hash and versions),
:mod:`~pipeline.bundle.schema` (the manifest's schema), :mod:`~pipeline.bundle.graphcheck`
(one file, no huge values), :mod:`~pipeline.bundle.signing` (Ed25519 signatures and which
keys a robot trusts) and :mod:`~pipeline.bundle.load` (read, verify, run) need numpy, onnx,
onnxruntime and cryptography only, so the runtime can import them;
:mod:`~pipeline.bundle.export` builds bundles from trained heads and needs the training stack.
"""
