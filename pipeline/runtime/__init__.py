"""The live runtime on the cell PC: numpy, onnx, onnxruntime and cryptography, nothing from training.

``load_bundle`` opens and checks a bundle; the recognizer, PRTM, robots and feedback build on it.
"""

from pipeline.bundle.load import Bundle
from pipeline.bundle.load import load as load_bundle

__all__ = ["Bundle", "load_bundle"]
