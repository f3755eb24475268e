# yaml-language-server: $schema=../schemas/profile.schema.json
# NOT RUNNABLE YET: its model needs the weights of a vision-language model to make the labels, and no
# model hub can be reached from this project (issue 6 is blocked on that); `rgs validate`
# reports the missing model and nothing else. Everything else in it is checked.
# Patch classifier trained on fully unsupervised labels from a vision-language model
# (0 = other/no_deploy, 1 = coral, 2 = rocky substrate/deploy), thresholding at 0.4.
version: 1
name: vlm-unsupervised-threshold-a0.4
description: >-
  Patch-level MobileNetV3-small trained on vision-language-model labels (no human labels),
  4 x 7 grid, thresholding with patches at alpha = 0.4 (paper, Table II).
vessel:
  name: RV Demo
  speed_mps: 1.0
  footprint_along_track_m: 1.5
  latency_budget_ms: 1000
labeling_scheme: vlm-unsupervised
classifier:
  level: patch
  backbone: mobilenet-v3-small
  model:
    path: ../models/mnv3s-vlm-unsupervised.onnx
    sha256: "0000000000000000000000000000000000000000000000000000000000000000"
  classes: [no_deploy, coral, deploy]
  output: logits
cameras:
  - id: down
    side: centre
    source: { folder: ../demo/frames/down }
decision:
  policy:
    path: ../plugins/dist/patch-threshold.wasm
    sha256: "8138d77e3d7358e078cfc61569f1f20d037b5315813e76df7c293d25138bcfc2"
  alpha: 0.4
dispenser:
  min_spacing_m: 2.0
  inventory: 200
  when_empty: continue-survey
outputs:
  decision_log: ../out/vlm-unsupervised/decisions.jsonl
