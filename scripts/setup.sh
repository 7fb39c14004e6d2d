#!/usr/bin/env bash
# Installs what the workspace needs on a fresh Debian machine (idempotent). Each section
# says which crate needs it. Run as root (CI and these machines run as root).
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
# (crates add their apt packages here, e.g. opencv: libopencv-dev clang libclang-dev)
if [ ${#need_apt[@]} -gt 0 ]; then
  missing=()
  for p in "${need_apt[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ ${#missing[@]} -gt 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
  fi
fi

# Python packages (crates add theirs here, e.g. models: onnxruntime==1.31.1).
need_pip=()
# models: runtime for ort, onnx for test models, numpy, pillow, tokenizers for the Python references.
need_pip+=(onnxruntime==1.31.1 onnx==1.23.2 numpy pillow tokenizers==0.22.2)
# bags: the Python MCAP reader the round-trip test and the decode benchmark compare against.
need_pip+=(mcap==1.6.0 mcap-ros2-support==0.6.0)
# agent: Eclipse Cyclone DDS, the stand-in ROS 2 robot of the interoperability test.
need_pip+=(cyclonedds==11.0.1)
if [ ${#need_pip[@]} -gt 0 ]; then
  python3 -m pip install -q "${need_pip[@]}"
fi
