//! The 1 kHz real-time tick thread with lock-free hand-over of inputs and commands.
