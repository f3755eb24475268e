"""The `rgs.*` ONNX metadata of the model contract (shared/DESIGN.md), writing and checking."""

from __future__ import annotations

from pathlib import Path

from . import CLASSES, INPUT_SIZE, MEAN, STD

MIN_OPSET = 17
LEVELS = ("patch", "image")
OUTPUTS = ("logits", "probabilities")
REQUIRED_KEYS = (
    "rgs.classes",
    "rgs.level",
    "rgs.input",
    "rgs.mean",
    "rgs.std",
    "rgs.output",
    "rgs.backbone",
    "rgs.labeling_scheme",
)


class ModelCheckError(ValueError):
    """An ONNX model that breaks the project's model contract; says which part and why."""


def _floats(v) -> str:
    return ",".join(f"{x:g}" for x in v)


def rgs_metadata(
    backbone: str,
    level: str = "patch",
    labeling_scheme: str = "human-patch",
    output: str = "logits",
    input_size: int = INPUT_SIZE,
    extra: dict[str, str] | None = None,
) -> dict[str, str]:
    if level not in LEVELS:
        raise ValueError(f"rgs.level must be one of {LEVELS}, got `{level}`")
    if output not in OUTPUTS:
        raise ValueError(f"rgs.output must be one of {OUTPUTS}, got `{output}`")
    if not backbone:
        raise ValueError("rgs.backbone must not be empty")
    md = {
        "rgs.classes": ",".join(CLASSES),
        "rgs.level": level,
        "rgs.input": f"{input_size}x{input_size}",
        "rgs.mean": _floats(MEAN),
        "rgs.std": _floats(STD),
        "rgs.output": output,
        "rgs.backbone": backbone,
        "rgs.labeling_scheme": labeling_scheme,
    }
    for k, v in (extra or {}).items():
        md[k] = str(v)
    return md


def set_metadata(model, metadata: dict[str, str]) -> None:
    """Replaces the model's entries for these keys, keeping other metadata_props."""
    keep = [p for p in model.metadata_props if p.key not in metadata]
    del model.metadata_props[:]
    for p in keep:
        model.metadata_props.add(key=p.key, value=p.value)
    for k, v in metadata.items():
        model.metadata_props.add(key=k, value=v)


def get_metadata(model) -> dict[str, str]:
    return {p.key: p.value for p in model.metadata_props}


def check_model(model_or_path, n_classes: int = len(CLASSES)) -> dict[str, str]:
    """onnx.checker, opset >= 17, one float NCHW input [N,3,S,S] with dynamic N, one [N, C]
    output, and every `rgs.*` key with a valid value. Returns the metadata."""
    import onnx

    model = onnx.load(str(model_or_path)) if isinstance(model_or_path, (str, Path)) else model_or_path
    where = str(model_or_path) if isinstance(model_or_path, (str, Path)) else "model"
    try:
        onnx.checker.check_model(model)
    except onnx.checker.ValidationError as e:
        raise ModelCheckError(f"{where}: onnx.checker failed: {e}") from e
    opset = max((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), default=0)
    if opset < MIN_OPSET:
        raise ModelCheckError(f"{where}: opset {opset} < {MIN_OPSET}")
    inits = {i.name for i in model.graph.initializer}
    inputs = [i for i in model.graph.input if i.name not in inits]
    if len(inputs) != 1 or len(model.graph.output) != 1:
        raise ModelCheckError(f"{where}: expected one input and one output, got {len(inputs)} and {len(model.graph.output)}")
    inp, out = inputs[0], model.graph.output[0]
    if inp.type.tensor_type.elem_type != onnx.TensorProto.FLOAT:
        raise ModelCheckError(f"{where}: input `{inp.name}` is not float32")
    dims = inp.type.tensor_type.shape.dim
    md = get_metadata(model)
    missing = [k for k in REQUIRED_KEYS if k not in md]
    if missing:
        raise ModelCheckError(f"{where}: metadata_props lack {missing}")
    size = md["rgs.input"]
    try:
        h, w = (int(v) for v in size.split("x"))
    except ValueError as e:
        raise ModelCheckError(f"{where}: rgs.input `{size}` is not HxW") from e
    if len(dims) != 4 or not dims[0].dim_param or dims[0].dim_value:
        raise ModelCheckError(f"{where}: input `{inp.name}` must be [N,3,H,W] with a dynamic N")
    if [d.dim_value for d in dims[1:]] != [3, h, w]:
        raise ModelCheckError(f"{where}: input `{inp.name}` shape {[d.dim_value for d in dims[1:]]} is not [3,{h},{w}] of rgs.input")
    odims = out.type.tensor_type.shape.dim
    if len(odims) != 2 or odims[1].dim_value != n_classes:
        raise ModelCheckError(f"{where}: output `{out.name}` must be [N,{n_classes}]")
    classes = md["rgs.classes"].split(",")
    if len(classes) != n_classes or len(set(classes)) != n_classes:
        raise ModelCheckError(f"{where}: rgs.classes `{md['rgs.classes']}` must name {n_classes} distinct classes")
    if md["rgs.level"] not in LEVELS:
        raise ModelCheckError(f"{where}: rgs.level `{md['rgs.level']}` not in {LEVELS}")
    if md["rgs.output"] not in OUTPUTS:
        raise ModelCheckError(f"{where}: rgs.output `{md['rgs.output']}` not in {OUTPUTS}")
    for key in ("rgs.mean", "rgs.std"):
        try:
            vals = [float(v) for v in md[key].split(",")]
        except ValueError as e:
            raise ModelCheckError(f"{where}: {key} `{md[key]}` is not comma-separated numbers") from e
        if len(vals) != 3:
            raise ModelCheckError(f"{where}: {key} must have 3 values")
    return md
