# yaml-language-server: $schema=../schemas/profile.schema.json
# The paper's best pipeline: a patch-level classifier and the spatial patch aggregation
# CNN at alpha = 0.3. The committed CNN was trained on the outputs of the best patch model,
# MobileNetV2 from ImageNet weights with its last blocks fine-tuned (models/mnv2-human-patch.md,
# models/spatial-aggregation.md), so this profile pairs the two; thresholding at alpha = 0.4 runs beside it as a shadow
# policy (logged, never actuating) so both can be compared on the same survey.
version: 1
name: spatial-aggregation-a0.3
description: >-
  Patch-level MobileNetV2 (ImageNet-initialised, human patch labels), 4 x 7 grid, spatial aggregation CNN
  over the probability grid, deploy when its probability exceeds alpha = 0.3 (paper, Table III).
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
  output: logits
  grid: { rows: 4, cols: 7 }
  execution_providers:
    - provider: cuda
    - provider: cpu
  threads: 2
cameras:
  - id: down
    side: centre
    source: { folder: ../demo/frames/down }
decision:
  policy:
    path: ../plugins/dist/spatial-aggregation.wasm
    sha256: "f6cb573d7240f681ac17cb7add4fb84a697fd33b9ea181d2cc8a14b5fa0386ab"
  alpha: 0.3
  assets:
    weights:
      path: ../models/spatial-aggregation.rgsw
      sha256: "cc93bd64c9140f552b2b45f73b766bc724533641bc21f23952f5700ea503c987"
  limits: { memory_mib: 16, time_per_call_ms: 20, fuel: 50000000 }
  shadow:
    - name: threshold-a0-4
      policy:
        path: ../plugins/dist/patch-threshold.wasm
        sha256: "8138d77e3d7358e078cfc61569f1f20d037b5315813e76df7c293d25138bcfc2"
      alpha: 0.4
      settings: { ratio: paper }
dispenser:
  min_spacing_m: 2.0
  inventory: 200
  when_empty: continue-survey
outputs:
  decision_log: ../out/spatial-aggregation/decisions.jsonl
  overlays: { enabled: true, dir: ../out/spatial-aggregation/overlays }
  geojson: ../out/spatial-aggregation/track.geojson
  report: ../out/spatial-aggregation/report.html
