//! Neural models behind traits: detector, segmenter, text embedder and VLM (ONNX Runtime via
//! `ort`). Not implemented yet: see issue D. The crate exists so the workspace layout is fixed.
