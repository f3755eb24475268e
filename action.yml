# A composite GitHub Action: `rgs validate --format github` on a repository's profiles, each
# finding an annotation on its file and line. It installs a released `rgs` (the tarball that
# `cargo xtask dist` makes, by version and sha256) instead of building ~480 crates from
# source on every run. Its steps are run against a local tarball by tests/ci_hooks.rs.
#
#   - uses: <owner>/<this repository>@<tag or commit>
#     with:
#       version: 0.1.0
#       sha256: <the tarball's line of the release's SHA256SUMS>
#       paths: profiles
#
# The programme's repository must hold the models and plugins its profiles pin, at the paths
# the profiles name (relative paths resolve from each profile's folder): the validator checks
# each pin against the bytes, so a pin it cannot read is a finding.
name: RGS validate
description: Validate RGS operational profiles (schema, meaning, and the pinned model and plugin) as workflow annotations
branding:
  icon: check-circle
  color: blue
inputs:
  paths:
    description: Profile files or folders to validate (space-separated; every *.yaml / *.yml under a folder)
    required: false
    default: profiles
  version:
    description: The rgs release to install (the version of its tarball)
    required: false
    default: "0.1.0"
  sha256:
    description: sha256 of the release tarball for the runner's architecture (from the release's SHA256SUMS); the install refuses any other bytes
    required: true
  url:
    description: Where the tarball is (default, the release asset of this action's repository for the version and the runner's architecture)
    required: false
    default: ""
  onnxruntime-version:
    description: Version of the onnxruntime Python package whose library runs the model checks
    required: false
    default: "1.31.1"
  onnxruntime-library:
    description: An ONNX Runtime library already on the runner (libonnxruntime.so); when set, no onnxruntime package is installed
    required: false
    default: ""
runs:
  using: composite
  steps:
    - name: Install rgs
      shell: bash
      run: |
        version="${{ inputs.version }}"
        name="rgs-$version-$(uname -m)-unknown-linux-gnu"
        url="${{ inputs.url }}"
        if [ -z "$url" ]; then
          url="$GITHUB_SERVER_URL/${{ github.action_repository }}/releases/download/v$version/$name.tar.gz"
        fi
        dir="$RUNNER_TEMP/rgs"
        mkdir -p "$dir"
        curl -fsSL --retry 3 -o "$dir/$name.tar.gz" "$url"
        echo "${{ inputs.sha256 }}  $dir/$name.tar.gz" | sha256sum --check --strict -
        tar -xzf "$dir/$name.tar.gz" -C "$dir"
        (cd "$dir/$name" && sha256sum --check --quiet --strict usr/share/rgs/SHA256SUMS)
        echo "$dir/$name/usr/bin" >> "$GITHUB_PATH"
    - name: Install ONNX Runtime
      shell: bash
      run: |
        lib="${{ inputs.onnxruntime-library }}"
        if [ -z "$lib" ]; then
          python3 -m venv "$RUNNER_TEMP/rgs-ort"
          "$RUNNER_TEMP/rgs-ort/bin/pip" install --quiet "onnxruntime==${{ inputs.onnxruntime-version }}"
          lib=$(ls "$RUNNER_TEMP"/rgs-ort/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.* | head -n 1)
        fi
        test -f "$lib"
        echo "ORT_DYLIB_PATH=$lib" >> "$GITHUB_ENV"
    - name: rgs validate
      shell: bash
      # the cameras' folders are on the boat, not on the runner: --no-sources
      run: rgs validate --no-sources --format github ${{ inputs.paths }}
