# Cases for the built-in image-level policy. The classes are in the research
# code's other order (0 coral, 1 deploy, 2 no_deploy): the policy finds `deploy` by name.
plugin: image-level
classes: [coral, deploy, no_deploy]
level: image
cases:
  - name: predicted deploy deploys
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, patches: "D"}
    expect: {deploy: true, score: 0.8, coverage: 0.0}
  - name: predicted coral holds
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, patches: "C"}
    expect: {deploy: false, score: 0.1, coverage: 1.0}
  - name: predicted no_deploy holds
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, patches: "N"}
    expect: {deploy: false, score: 0.1, coverage: 0.0}
  - name: deploy barely the largest (0.34 vs 0.33)
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, probs: [0.33, 0.34, 0.33]}
    expect: {deploy: true, score: 0.34}
  - name: per side, port deploys and starboard holds; fused mean deploys
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, probs: [0.05, 0.9, 0.05]}
      - {id: starboard-0, side: starboard, rows: 1, cols: 1, patches: "N"}
    expect: {deploy: true, score: 0.5, sides: {port: true, starboard: false}}
  - name: per side off
    settings: {per_side: false}
    cameras:
      - {id: port-0, side: port, rows: 1, cols: 1, patches: "D"}
      - {id: starboard-0, side: starboard, rows: 1, cols: 1, patches: "D"}
    expect: {deploy: true, sides: {}}
