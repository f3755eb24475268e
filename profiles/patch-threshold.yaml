# yaml-language-server: $schema=../schemas/profile.schema.json
# The paper's patch-level pipeline with "thresholding with patches" at its operating
# point alpha = 0.4: the light patch model, MobileNetV2 from ImageNet weights (the last blocks
# fine-tuned, models/mnv2-human-patch.md), on a 4 x 7 grid, human patch labels.
version: 1
name: patch-threshold-a0.4
description: >-
  Patch-level MobileNetV2 classifier (ImageNet-initialised, human patch labels), 4 x 7 grid, deploy when the
  ratio of deploy patches to no_deploy + coral patches exceeds alpha = 0.4 (paper, Table III).
vessel:
  name: RV Demo
  speed_mps: 1.0
  footprint_along_track_m: 1.5
labeling_scheme: human-patch
classifier:
  level: patch
  backbone: { other: mobilenet-v2 }
  model:
    path: ../models/mnv2-human-patch.onnx
    sha256: "1a39928671dc62ece524075effc80271cd0c06902f927c9335f9b1601d2783d4"
  classes: [no_deploy, coral, deploy]
  input: { width: 256, height: 256 }
  normalization:
    mean: [0.485, 0.456, 0.406]
    std: [0.229, 0.224, 0.225]
  output: logits
  grid: { rows: 4, cols: 7 }
  execution_providers:
    - provider: tensorrt
      device_id: 0
      fp16: true
      engine_cache_dir: ../.cache/tensorrt
    - provider: cuda
      device_id: 0
    - provider: cpu
cameras:
  - id: down
    side: centre
    source: { folder: ../demo/frames/down }
decision:
  policy:
    path: ../plugins/dist/patch-threshold.wasm
    sha256: "8138d77e3d7358e078cfc61569f1f20d037b5315813e76df7c293d25138bcfc2"
  alpha: 0.4
  settings:
    ratio: paper
  limits: { memory_mib: 16, time_per_call_ms: 20, fuel: 50000000 }
  fail_safe: no-deploy
  max_consecutive_failures: 5
dispenser:
  min_spacing_m: 2.0
  inventory: 200
  when_empty: continue-survey
outputs:
  decision_log: ../out/patch-threshold/decisions.jsonl
  overlays: { enabled: true, dir: ../out/patch-threshold/overlays, format: jpeg }
  geojson: ../out/patch-threshold/track.geojson
  report: ../out/patch-threshold/report.html
