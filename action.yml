# A composite GitHub Action: `rgs validate --format github` on a repository's profiles, each
# finding an annotation on its file and line. Checked by tests/ci_hooks.rs; it cannot run here.
#
#   - uses: <owner>/<this repository>@<tag or commit>
#     with:
#       paths: profiles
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
  onnxruntime-version:
    description: Version of the onnxruntime Python package whose library runs the model checks
    required: false
    default: "1.31.1"
runs:
  using: composite
  steps:
    - name: Install rgs
      shell: bash
      run: |
        cargo install --locked --path "${{ github.action_path }}/runtime" --root "$RUNNER_TEMP/rgs"
        echo "$RUNNER_TEMP/rgs/bin" >> "$GITHUB_PATH"
    - name: Install ONNX Runtime
      shell: bash
      run: |
        python3 -m venv "$RUNNER_TEMP/rgs-ort"
        "$RUNNER_TEMP/rgs-ort/bin/pip" install --quiet "onnxruntime==${{ inputs.onnxruntime-version }}"
        lib=$(ls "$RUNNER_TEMP"/rgs-ort/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.* | head -n 1)
        echo "ORT_DYLIB_PATH=$lib" >> "$GITHUB_ENV"
    - name: rgs validate
      shell: bash
      run: rgs validate --format github ${{ inputs.paths }}
