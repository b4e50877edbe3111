//! The classical washout filters of the seed's Table 1 (baseline).
