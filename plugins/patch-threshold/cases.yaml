# Cases for the built-in patch-threshold policy (cargo test -p rgs-policy-host, or
# `rgs plugin test plugins/dist/patch-threshold.wasm --cases plugins/patch-threshold/cases.yaml`).
# Patch letters: N no_deploy, C coral, D deploy (p = 0.8 for that class, 0.1 for the others).
plugin: patch-threshold
classes: [no_deploy, coral, deploy]
level: patch
settings: {ratio: paper}
cases:
  - name: paper ratio 8/20 = 0.4 at alpha 0.4 holds (boundary)
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDCCCCCNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.4, coverage: 0.1786}
  - name: paper ratio 9/19 = 0.474 deploys
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDCCCCCNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.4737, coverage: 0.1786}
  - name: research ratio 9/28 = 0.321 holds
    alpha: 0.4
    settings: {ratio: research}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDCCCCCNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.3214}
  - name: research ratio 7/28 = 0.25 at alpha 0.25 holds (boundary)
    alpha: 0.25
    settings: {ratio: research}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDNNNNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.25}
  - name: research ratio 12/28 = 0.429 deploys
    alpha: 0.4
    settings: {ratio: research}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDCCCNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.4286, coverage: 0.1071}
  - name: every patch deploy (infinite paper ratio)
    alpha: 0.9
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDDDDDDDDDDDDDD"}
    expect: {deploy: true, score: 1.0, coverage: 0.0}
  - name: per side, port deploys and starboard holds; pooled 16/40 = 0.4 holds
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDNNNNNNNNNNNNNN"}
      - {id: starboard-0, side: starboard, rows: 4, cols: 7, patches: "DDCCNNNNNNNNNNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.4, sides: {port: true, starboard: false}}
  - name: no alpha gives the fail-safe
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDDDDDDNNNNNNNN"}
    expect: {deploy: false, fail_safe: true}
