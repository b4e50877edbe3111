//! Point location in the stored binary search tree and evaluation of the affine law (allocation-free).
