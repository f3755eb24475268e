# Cases for the Python example coral-guard-py (`rgs plugin test
# target-plugins/examples/coral-guard-py.wasm --cases plugins/examples/coral-guard-py/cases.yaml`).
# Patch letters: N no_deploy, C coral, D deploy (p = 0.8 for that class, 0.1 for the others).
plugin: coral-guard-py
classes: [no_deploy, coral, deploy]
level: patch
settings: {max_coral: 0.25}
cases:
  - name: paper ratio 9/19 = 0.474 over little coral deploys
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDCCCCCNNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.4737, coverage: 0.1786}
  - name: paper ratio 8/20 = 0.4 at alpha 0.4 holds (boundary)
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDCCCCCNNNNNNNNNNNNNNN"}
    expect: {deploy: false, score: 0.4}
  - name: a high ratio over live coral (9/28 coral = 0.32 > 0.25) holds
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDCCCCCCCCCNNNN"}
    expect: {deploy: false, coverage: 0.3214}
  - name: the same frame with max_coral 0.5 deploys
    alpha: 0.4
    settings: {max_coral: 0.5}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDCCCCCCCCCNNNN"}
    expect: {deploy: true, score: 1.0, coverage: 0.3214}
  - name: research ratio 12/28 = 0.429 deploys
    alpha: 0.4
    settings: {ratio: research}
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDCCCNNNNNNNNNNNNN"}
    expect: {deploy: true, score: 0.4286, coverage: 0.1071}
  - name: per side, port deploys and starboard holds over coral
    alpha: 0.4
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDNNNNNNNNNNNNNN"}
      - {id: starboard-0, side: starboard, rows: 4, cols: 7, patches: "DDDDDDDDDDDDCCCCCCCCCCNNNNNN"}
    expect: {deploy: true, sides: {port: true, starboard: false}}
  - name: no alpha gives the fail-safe
    cameras:
      - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDDDDDDDDDDDDDNNNNNNNN"}
    expect: {deploy: false, fail_safe: true}
