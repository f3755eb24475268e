# yaml-language-server: $schema=../schemas/profile.schema.json
# The paper's best pipeline: patch-level MobileNetV3-small and the spatial patch
# aggregation CNN at alpha = 0.3; thresholding at alpha = 0.4 runs beside it as a shadow
# policy (logged, never actuating) so both can be compared on the same survey.
version: 1
name: spatial-aggregation-a0.3
description: >-
  Patch-level MobileNetV3-small (human patch labels), 4 x 7 grid, spatial aggregation CNN
  over the probability grid, deploy when its probability exceeds alpha = 0.3 (paper, Table III).
vessel:
  name: RV Demo
  speed_mps: 1.0
  footprint_along_track_m: 1.5
labeling_scheme: human-patch
classifier:
  level: patch
  backbone: mobilenet-v3-small
  model:
    path: ../models/mnv3s-human-patch.onnx
    sha256: "0000000000000000000000000000000000000000000000000000000000000000"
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
    sha256: "0000000000000000000000000000000000000000000000000000000000000000"
  alpha: 0.3
  assets:
    weights:
      path: ../models/spatial-aggregation.rgsw
      sha256: "0000000000000000000000000000000000000000000000000000000000000000"
  limits: { memory_mib: 16, time_per_call_ms: 20, fuel: 50000000 }
  shadow:
    - name: threshold-a0-4
      policy:
        path: ../plugins/dist/patch-threshold.wasm
        sha256: "0000000000000000000000000000000000000000000000000000000000000000"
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
