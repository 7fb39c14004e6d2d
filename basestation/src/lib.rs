//! The basestation: map aggregation, subtask generation, validation, assignment and refinement.
//! Not implemented yet: see issue H.
