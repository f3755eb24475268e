# yaml-language-server: $schema=../schemas/profile.schema.json
# The paper's image-level pipeline: one class for the whole frame, human image labels;
# deploy iff the predicted class is deploy. No alpha, no grid.
version: 1
name: image-level
description: >-
  Image-level MobileNetV3-small classifier trained on human image-level Deploy / No-Deploy
  labels; deploy iff the frame's argmax class is deploy (paper, Table III).
vessel:
  name: RV Demo
  speed_mps: 1.0
  footprint_along_track_m: 1.5
labeling_scheme: human-image
classifier:
  level: image
  backbone: mobilenet-v3-small
  model:
    path: ../models/mnv3s-human-image.onnx
    sha256: "0000000000000000000000000000000000000000000000000000000000000000"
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
    sha256: "238262fc7e010120825b738423914057e80e670ae0d1cb250af1826dadb4fd5f"
dispenser:
  min_spacing_m: 2.0
  inventory: 200
  when_empty: continue-survey
outputs:
  decision_log: ../out/image-level/decisions.jsonl
  report: ../out/image-level/report.html
