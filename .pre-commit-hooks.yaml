# pre-commit hooks of this repository (https://pre-commit.com): in a programme's repository of
# profiles, add to .pre-commit-config.yaml
#
#   repos:
#     - repo: <this repository's URL>
#       rev: <a tag or commit>
#       hooks:
#         - id: rgs-validate
#           args: [--rgs-version, 0.1.0, --rgs-sha256, <the tarball's sha256 from SHA256SUMS>]
#
# The hook runs `rgs validate` on the staged profiles: a profile the validator refuses blocks
# the commit, with each finding at file:line:column. `rgs` is the released tarball of that
# version (`cargo xtask dist`), fetched once and checked against the sha256 before it runs
# (deploy/pre-commit/rgs-validate; `--rgs-url` for a mirror); without `--rgs-sha256` the hook
# runs the `rgs` on PATH. ONNX Runtime is found through ORT_DYLIB_PATH for the model checks.
# The programme's repository must hold the models and plugins its profiles pin, at the paths
# they name: each pin is checked against the bytes. By default the hook takes YAML files
# under a `profiles/` folder; set `files:` in your config to match where your profiles live.
- id: rgs-validate
  name: rgs validate (RGS operational profiles)
  description: Checks RGS operational profiles against the schema, their meaning, and the model and plugin they pin.
  entry: deploy/pre-commit/rgs-validate
  language: script
  files: (^|/)profiles/.*\.ya?ml$
  types: [yaml]
  require_serial: false
