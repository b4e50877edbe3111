//! One tick in the order every caller runs it: the tick's control requests, then its
//! inputs, then [`Cueing::tick`].
//!
//! The real-time engine, the offline drive and the replay of a logged session all go
//! through [`step`], so a replay reproduces the engine's commands bit for bit. What the
//! step does besides the command (request verdicts, input verdicts, state changes) goes to
//! a [`StepEvents`] sink, in the order it happens. Allocation-free.

use std::borrow::Borrow;

use crate::cueing::{Cueing, FirstMove};
use crate::sample::{InputVerdict, PlatformCommand, TickInfo, VehicleSample};
use crate::supervisor::{ControlRequest, SupervisorState, TransitionCause};

/// Receives what one [`step`] does, in order. Every method has an empty default.
pub trait StepEvents<T> {
    /// A request was applied (`accepted`) or refused as an invalid transition.
    fn request(&mut self, _request: ControlRequest, _accepted: bool) {}
    /// An input was validated; it is the reference of this tick when accepted.
    fn input(&mut self, _input: &T, _verdict: InputVerdict) {}
    /// The supervisor state changed (by a request or by the tick's update), for `_cause`.
    fn state(&mut self, _from: SupervisorState, _to: SupervisorState, _cause: TransitionCause) {}
}

/// A sink that ignores everything.
pub struct NoEvents;

impl<T> StepEvents<T> for NoEvents {}

/// Apply `requests` in order, then hand over `inputs` in order, then run one tick into
/// `command`; the tick's diagnostics. Inputs are anything that borrows as a
/// [`VehicleSample`] (the engine's carry their receive time).
pub fn step<T: Borrow<VehicleSample>>(
    cueing: &mut Cueing,
    requests: impl IntoIterator<Item = ControlRequest>,
    inputs: impl IntoIterator<Item = T>,
    command: &mut PlatformCommand,
    events: &mut impl StepEvents<T>,
) -> TickInfo {
    step_with(cueing, requests, inputs, command, events, None)
}

/// As [`step`]; with `law`, the tick takes every MPC axis's first move from it
/// ([`Cueing::tick_with`]).
pub fn step_with<T: Borrow<VehicleSample>>(
    cueing: &mut Cueing,
    requests: impl IntoIterator<Item = ControlRequest>,
    inputs: impl IntoIterator<Item = T>,
    command: &mut PlatformCommand,
    events: &mut impl StepEvents<T>,
    law: Option<&mut (dyn FirstMove + '_)>,
) -> TickInfo {
    let mut last_state = cueing.state();
    for request in requests {
        let accepted = cueing.request(request).is_ok();
        events.request(request, accepted);
        let now = cueing.state();
        if now != last_state {
            events.state(last_state, now, cueing.transition_cause());
            last_state = now;
        }
    }
    for input in inputs {
        let verdict = cueing.push_input(input.borrow());
        events.input(&input, verdict);
    }
    let info = match law {
        Some(law) => cueing.tick_with(command, law),
        None => cueing.tick(command),
    };
    if info.state != last_state {
        events.state(last_state, info.state, cueing.transition_cause());
    }
    info
}
