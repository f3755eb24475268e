"""RGS training toolkit: patch data sets from real reef imagery, training, evaluation and
ONNX export with the `rgs.*` metadata of the project's model contract.

Modules that need PyTorch (`models`, `train`, `export`, `spatial`, the training part of
`image`) import it lazily; the rest (data sets, label mapping, frame labels, focal-loss
reference, metrics, metadata, `requant` with ONNX Runtime) runs with numpy only.
"""

CLASSES = ("no_deploy", "coral", "deploy")
"""Class order of every model this toolkit writes (`rgs.classes`)."""

MEAN = (0.485, 0.456, 0.406)
STD = (0.229, 0.224, 0.225)
INPUT_SIZE = 256
GRID_ROWS = 4
GRID_COLS = 7

__version__ = "0.1.0"
