# case: schema: outputs.frames.every_n is 0
version: 1
name: golden-base
description: A valid profile that each invalid case breaks in one way.
vessel:
  name: RV Golden
  speed_mps: 1.0
  footprint_along_track_m: 1.5
labeling_scheme: human-patch
classifier:
  level: patch
  backbone: { other: tiny-cnn }
  model:
    path: ../fixtures/model.onnx
    sha256: "057eb1b1d46f49fc381a0f4a2a6d1dc0f50b9521c3b15da078cc056abdd53e5b"
  classes: [no_deploy, coral, deploy]
  input: { width: 32, height: 32 }
  normalization:
    mean: [0.485, 0.456, 0.406]
    std: [0.229, 0.224, 0.225]
  output: logits
  grid: { rows: 4, cols: 7 }
  execution_providers:
    - provider: cuda
      device_id: 0
    - provider: cpu
cameras:
  - id: port
    side: port
    source: { folder: frames/port }
  - id: starboard
    side: starboard
    source: { folder: frames/starboard }
fusion: unified
decision:
  policy:
    path: ../fixtures/policy.wasm
    sha256: "d6316019a75d34ff0be7a2486ee5c4643ef25f2d122d9ee5bd320862f0b56e7b"
  alpha: 0.4
  settings:
    ratio: paper
  assets:
    weights:
      path: ../fixtures/weights.bin
      sha256: "828952d9cad7a0046f7cc2e721abbd561248a6bdc2bdbd76e4d4553e1cb9c9d3"
  limits: { memory_mib: 16, time_per_call_ms: 20, fuel: 50000000 }
  fail_safe: no-deploy
dispenser:
  min_spacing_m: 2.0
  inventory: 100
  when_empty: continue-survey
outputs:
  decision_log: out/decisions.jsonl
  overlays: { enabled: true, dir: out/overlays }
  geojson: out/track.geojson
  report: out/report.html
  frames: { dir: out/frames, every_n: 0 }
