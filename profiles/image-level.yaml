# yaml-language-server: $schema=../schemas/profile.schema.json
# The paper's image-level pipeline: one class for the whole frame; deploy iff the predicted
# class is deploy. No alpha, no grid. The model (models/mnv2-human-image.md) learnt
# frame classes derived from the Moorea expert points, not an ecologist's per-frame call.
version: 1
name: image-level
description: >-
  Image-level MobileNetV2 classifier (ImageNet features, head trained on Moorea frames
  labelled from the expert points); deploy iff the frame's argmax class is deploy (paper,
  Table III).
vessel:
  name: RV Demo
  speed_mps: 1.0
  footprint_along_track_m: 1.5
labeling_scheme: human-image
classifier:
  level: image
  backbone: { other: mobilenet-v2 }
  model:
    path: ../models/mnv2-human-image.onnx
    sha256: "fc70b71030e251af02d4d9a3e61d2882b581b43a542019ae6699703c4f93c62e"
  classes: [no_deploy, coral, deploy]
  output: logits
  execution_providers:
    - provider: cpu
cameras:
  - id: down
    side: centre
    source: { folder: ../demo/frames/down }
decision:
  policy:
    path: ../plugins/dist/image-level.wasm
    sha256: "00a990248e788f94221e09af06f0e5c74b67ef4d7fa3aa17ad7248ea28e68d59"
dispenser:
  min_spacing_m: 2.0
  inventory: 200
  when_empty: continue-survey
outputs:
  decision_log: ../out/image-level/decisions.jsonl
  report: ../out/image-level/report.html
