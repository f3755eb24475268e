# yaml-language-server: $schema=../schemas/profile.schema.json
# A vessel with a port and a starboard camera, each side's dispenser deciding for itself
# from its own camera's patches (thresholding at alpha = 0.4).
version: 1
name: two-camera-per-side
description: >-
  Port and starboard cameras, patch-level MobileNetV2 (ImageNet-initialised), per-side fusion: each side's
  dispenser drops on its own camera's analysis, thresholding with patches at alpha = 0.4.
vessel:
  name: RV Demo Twin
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
    - provider: tensorrt
      fp16: true
    - provider: cpu
cameras:
  - id: port
    side: port
    source: { folder: ../demo/frames/port }
    footprint_across_track_m: 1.2
  - id: starboard
    side: starboard
    source: { folder: ../demo/frames/starboard }
    footprint_across_track_m: 1.2
fusion:
  per-side: [port, starboard]
frame_sync:
  tolerance_ms: 50
  on_missing_camera: decide-on-available
decision:
  policy:
    path: ../plugins/dist/patch-threshold.wasm
    sha256: "8138d77e3d7358e078cfc61569f1f20d037b5315813e76df7c293d25138bcfc2"
  alpha: 0.4
  settings: { ratio: paper }
dispenser:
  min_spacing_m: 3.0
  inventory: 150
  when_empty: stop-run
  trigger: { udp: "127.0.0.1:47000" }
outputs:
  decision_log: ../out/two-camera/decisions.jsonl
  overlays: { enabled: true, dir: ../out/two-camera/overlays, format: png }
  geojson: ../out/two-camera/track.geojson
  report: ../out/two-camera/report.html
