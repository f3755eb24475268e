# The image of deploy/kuberay/rayjob.yaml: Ray with the rgs package (and ONNX Runtime from
# the onnxruntime package, which rgs finds by itself). Documented, not built here.
#
#   docker build -f deploy/kuberay/Dockerfile -t registry.example.invalid/reef/rgs-batch:0.1.0 .

FROM rust:1.95-bookworm AS wheel
RUN apt-get update && apt-get install -y --no-install-recommends python3.11 python3-pip python3-venv \
    && python3 -m venv /opt/build && /opt/build/bin/pip install maturin==1.16.0
WORKDIR /src
COPY . .
RUN /opt/build/bin/maturin build --release --manifest-path crates/python/Cargo.toml \
    --interpreter python3.11 --out /wheels

FROM rayproject/ray:2.60.0-py311
COPY --from=wheel /wheels /wheels
RUN pip install --no-cache-dir /wheels/*.whl "ray[data]==2.60.0" pyarrow==26.0.1 pandas==3.1.1 onnxruntime==1.31.1
