# Cases for the built-in spatial-aggregation policy with the hand-built weights
# ramp-weights.rgsw (tools/make_weights.py ramp): p = sigmoid(20 (m - 0.35)), m = the
# grid's mean deploy probability; with patch letters (0.8 / 0.1), m = 0.1 + 0.7 d / 28.
plugin: spatial-aggregation
classes: [no_deploy, coral, deploy]
level: patch
assets: {weights: ramp-weights.rgsw}
cases:
  - name: no deploy patch holds
    alpha: 0.3
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "CCCCCCCCCCNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.0067, coverage: 0.3571}
  - name: 8 deploy patches, p = 0.269 below alpha 0.3 holds
    alpha: 0.3
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDNNNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.2689}
  - name: 9 deploy patches, p = 0.378 above alpha 0.3 deploys
    alpha: 0.3
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDNNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.3775}
  - name: 14 deploy patches deploys
    alpha: 0.3
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.8808}
  - name: per side, port deploys and starboard holds; mean 0.503 deploys
    alpha: 0.3
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDDDDDDDDDDDDDD"}
      - {id: starboard-0, side: starboard, rows: 4, cols: 7, patches: "NNNNNNNNNNNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.5033, sides: {port: true, starboard: false}}
  - name: per side off
    alpha: 0.3
    settings: {per_side: false}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDNNNNNNNNNNNNNN"}
      - {id: starboard-0, side: starboard, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.8808, sides: {}}
