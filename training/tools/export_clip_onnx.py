#!/usr/bin/env python3
"""Exports an open_clip CLIP model to the two ONNX encoders `rgs-train label clip` reads, and
copies CLIP's BPE vocabulary beside them. Run it where the weights can be downloaded (not in
CI, which has neither torch nor a model hub):

    pip install torch open-clip-torch onnx
    python training/tools/export_clip_onnx.py --model ViT-B-32 --pretrained openai --out clip-vit-b32/

writes `image_encoder.onnx` (float32 [N, 3, S, S] -> [N, D], S = the model's image size, 224
for ViT-B-32), `text_encoder.onnx` (int64 [N, 77] token ids -> [N, D]), `bpe_simple_vocab_16e6.txt.gz`
and `export.json` (model, weights, opset, the embeddings' agreement with PyTorch). Then:

    rgs-train label clip --image-encoder clip-vit-b32/image_encoder.onnx \\
        --text-encoder clip-vit-b32/text_encoder.onnx --vocab clip-vit-b32/bpe_simple_vocab_16e6.txt.gz \\
        --out out/clip-labels.csv
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="ViT-B-32", help="open_clip architecture (default: %(default)s)")
    ap.add_argument("--pretrained", default="openai", help="open_clip weights tag (default: %(default)s)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--opset", type=int, default=17)
    a = ap.parse_args(argv)

    import numpy as np
    import open_clip
    import torch

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    model, _, _ = open_clip.create_model_and_transforms(a.model, pretrained=a.pretrained)
    model.eval()
    size = model.visual.image_size
    size = size[0] if isinstance(size, (tuple, list)) else int(size)
    tokenizer = open_clip.get_tokenizer(a.model)

    class Image(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            return self.m.encode_image(pixel_values)

    class Text(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, input_ids):
            return self.m.encode_text(input_ids)

    import inspect

    # the TorchScript exporter (torch >= 2.5 would otherwise pick the dynamo one)
    kw = {"dynamo": False} if "dynamo" in inspect.signature(torch.onnx.export).parameters else {}
    img_x = torch.randn(2, 3, size, size)
    txt_x = tokenizer(["a photo of coral", "a photo of sand"])
    with torch.no_grad():
        torch.onnx.export(Image(model), (img_x,), str(out / "image_encoder.onnx"), opset_version=a.opset,
                          input_names=["pixel_values"], output_names=["image_embeds"],
                          dynamic_axes={"pixel_values": {0: "N"}, "image_embeds": {0: "N"}}, **kw)
        torch.onnx.export(Text(model), (txt_x,), str(out / "text_encoder.onnx"), opset_version=a.opset,
                          input_names=["input_ids"], output_names=["text_embeds"],
                          dynamic_axes={"input_ids": {0: "N"}, "text_embeds": {0: "N"}}, **kw)
        ref_img = model.encode_image(img_x).numpy()
        ref_txt = model.encode_text(txt_x).numpy()

    vocab = Path(open_clip.__file__).with_name("bpe_simple_vocab_16e6.txt.gz")
    shutil.copy(vocab, out / vocab.name)

    import onnxruntime as ort

    si = ort.InferenceSession(str(out / "image_encoder.onnx"), providers=["CPUExecutionProvider"])
    st = ort.InferenceSession(str(out / "text_encoder.onnx"), providers=["CPUExecutionProvider"])
    d_img = float(np.abs(si.run(None, {"pixel_values": img_x.numpy()})[0] - ref_img).max())
    d_txt = float(np.abs(st.run(None, {"input_ids": txt_x.numpy().astype(np.int64)})[0] - ref_txt).max())

    # the toolkit's tokenizer must give open_clip's ids
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from rgs_train.clip_tokenizer import ClipTokenizer

    ours = ClipTokenizer(out / vocab.name).tokenize(["a photo of coral", "a photo of sand"])
    same_ids = bool((ours == txt_x.numpy()).all())
    info = {"model": a.model, "pretrained": a.pretrained, "image_size": size, "opset": a.opset,
            "max_abs_diff_image": d_img, "max_abs_diff_text": d_txt, "tokenizer_matches_open_clip": same_ids,
            "open_clip": open_clip.__version__, "torch": torch.__version__}
    (out / "export.json").write_text(json.dumps(info, indent=1) + "\n")
    print(json.dumps(info, indent=1))
    return 0 if same_ids and max(d_img, d_txt) < 1e-3 else 1


if __name__ == "__main__":
    raise SystemExit(main())
