//! The braking laws of the seed: table 2 (constant u_thd) and eq. (14).
