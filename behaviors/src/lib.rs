//! The behavior catalog shared by planner and agent (signatures, capability arguments,
//! preconditions, outcomes) and their execution logic. Not implemented yet: see issue G.
