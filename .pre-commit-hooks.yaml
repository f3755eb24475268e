# pre-commit hooks of this repository (https://pre-commit.com): in a programme's repository of
# profiles, add to .pre-commit-config.yaml
#
#   repos:
#     - repo: <this repository's URL>
#       rev: <a tag or commit>
#       hooks:
#         - id: rgs-validate
#
# The hook runs `rgs validate` on the staged profiles: a profile the validator refuses blocks
# the commit, with each finding at file:line:column. `rgs` must be on PATH
# (`cargo install --locked --path runtime` from a checkout of this repository), with ONNX
# Runtime where it finds it (ORT_DYLIB_PATH, or the library beside a checkout's .tools/) for
# the model checks. By default the hook takes YAML files under a `profiles/` folder; set
# `files:` in your config to match where your profiles live.
- id: rgs-validate
  name: rgs validate (RGS operational profiles)
  description: Checks RGS operational profiles against the schema, their meaning, and the model and plugin they pin.
  entry: rgs validate
  language: system
  files: (^|/)profiles/.*\.ya?ml$
  types: [yaml]
  require_serial: false
