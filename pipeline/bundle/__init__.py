"""The versioned ONNX bundle that leaves the lab for the cell PC.

:mod:`~pipeline.bundle.manifest` (the manifest, its content hash and versions) and
:mod:`~pipeline.bundle.load` (read, verify, run) need numpy, onnx and onnxruntime only, so the
runtime can import them; :mod:`~pipeline.bundle.export` builds bundles from trained heads and
needs the training stack.
"""
