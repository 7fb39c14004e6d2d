//! The per-robot agent: robot profile, ROS 2 I/O and the zenoh link to the basestation.
//! Not implemented yet: see issue G.
