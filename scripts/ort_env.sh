# Sourced by scripts/test.sh and scripts/run.sh (or by hand: `. scripts/ort_env.sh`): unless
# ORT_DYLIB_PATH is set already, point it at the ONNX Runtime shared library of the Python
# `onnxruntime` package that scripts/setup.sh installs (the `ort` crate loads it at run time).
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ort_capi=$(python3 -c 'import onnxruntime, os; print(os.path.join(os.path.dirname(onnxruntime.__file__), "capi"))') || {
    echo "scripts/ort_env.sh: python3 cannot import onnxruntime (run scripts/setup.sh)" >&2
    return 1 2>/dev/null || exit 1
  }
  # The fully versioned file is the library itself (the others are links to it).
  ort_lib=$(ls "$ort_capi"/libonnxruntime.so.* 2>/dev/null | awk '{ print length, $0 }' | sort -n | tail -1 | cut -d' ' -f2-)
  if [ -z "$ort_lib" ]; then
    echo "scripts/ort_env.sh: no libonnxruntime.so.* in $ort_capi" >&2
    return 1 2>/dev/null || exit 1
  fi
  export ORT_DYLIB_PATH="$ort_lib"
  unset ort_capi ort_lib
fi
