//! `Cueing.replay`: re-run a logged session tick by tick in one call, GIL released.
//!
//! Per tick, through the engine's own step (`mca_core::step`): the control requests of
//! that tick (a refusal is ignored, as the engine only reports it), then every input of
//! that tick in row order, then one tick. Arguments are checked before anything runs.

use mca_core::cueing::Cueing;
use mca_core::drive::check_output;
use mca_core::sample::{InputVerdict, PlatformCommand, TickInfo, VehicleSample};
use mca_core::step::{step, StepEvents};
use mca_core::supervisor::ControlRequest;
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{input, to_py};
use crate::names;
use crate::samples::sample_from;

/// Columns of one input row: `[tick, seq, t, ax, ay, az, p, q, r]`.
pub const INPUT_WIDTH: usize = 9;

/// A validated replay: inputs and requests as offsets from the first tick.
pub struct Plan {
    pub n_ticks: usize,
    pub inputs: Vec<(usize, VehicleSample)>,
    pub requests: Vec<(usize, ControlRequest)>,
}

/// `tick` as an offset into `[first, first + n_ticks)`, or an InputError naming `what`.
fn offset(tick: f64, first: u64, n_ticks: usize, what: &str) -> PyResult<usize> {
    let last = first as f64 + n_ticks as f64; // exclusive; exact below 2^53
    if !(tick.is_finite() && tick.fract() == 0.0 && tick >= first as f64 && tick < last) {
        return Err(input(format!(
            "{what} tick {tick} is not an integer in [{first}, {last}) (the replay's ticks)"
        )));
    }
    Ok((tick as u64 - first) as usize)
}

/// Check the arguments of `replay` against a Cueing whose next tick is `first`.
pub fn plan(
    first: u64,
    n_ticks: usize,
    inputs: &PyReadonlyArray2<'_, f64>,
    requests: &[(i64, String)],
) -> PyResult<Plan> {
    check_output(n_ticks as f64).map_err(to_py)?;
    let shape = inputs.shape();
    if shape.len() != 2 || shape[1] != INPUT_WIDTH {
        return Err(input(format!(
            "inputs must have shape (k, 9) [tick, seq, t, ax, ay, az, p, q, r], got {shape:?}"
        )));
    }
    let flat = inputs
        .as_slice()
        .map_err(|_| input("inputs must be a C-contiguous float64 array"))?;
    let mut rows = Vec::with_capacity(shape[0]);
    for row in flat.chunks_exact(INPUT_WIDTH) {
        let at = offset(row[0], first, n_ticks, "input")?;
        if rows.last().is_some_and(|&(prev, _)| at < prev) {
            return Err(input(format!(
                "inputs must be sorted by tick: tick {} after a later one",
                row[0]
            )));
        }
        rows.push((at, sample_from(&row[1..])?));
    }
    let mut reqs = Vec::with_capacity(requests.len());
    for (tick, name) in requests {
        let at = offset(*tick as f64, first, n_ticks, "request")?;
        reqs.push((at, names::request(name)?));
    }
    // Stable: requests of one tick keep their given order.
    reqs.sort_by_key(|&(at, _)| at);
    Ok(Plan {
        n_ticks,
        inputs: rows,
        requests: reqs,
    })
}

/// What the last tick of a replay left behind (for `last_tick` / `last_verdict`).
pub struct Last {
    pub command: PlatformCommand,
    pub info: TickInfo,
    pub verdict: Option<InputVerdict>,
}

/// Keeps the verdict of the tick's last input (a refused request is ignored: the engine
/// only reports it as an event).
struct LastVerdict(Option<InputVerdict>);

impl StepEvents<&VehicleSample> for LastVerdict {
    fn input(&mut self, _input: &&VehicleSample, verdict: InputVerdict) {
        self.0 = Some(verdict);
    }
}

/// Run the plan on `cueing`, each tick through [`mca_core::step::step`] as in the engine;
/// the commands, row-major `(n_ticks, 19)`.
pub fn run(cueing: &mut Cueing, plan: &Plan, last: &mut Last) -> Vec<f64> {
    let mut out = vec![0.0; plan.n_ticks * 19];
    let (mut i_in, mut i_req) = (0, 0);
    for (k, row) in out.chunks_exact_mut(19).enumerate() {
        let n_req = plan.requests[i_req..]
            .iter()
            .take_while(|(at, _)| *at == k)
            .count();
        let n_in = plan.inputs[i_in..]
            .iter()
            .take_while(|(at, _)| *at == k)
            .count();
        let requests = plan.requests[i_req..i_req + n_req].iter().map(|&(_, r)| r);
        let inputs = plan.inputs[i_in..i_in + n_in].iter().map(|(_, s)| s);
        let mut verdict = LastVerdict(None); // as `step(None)` when the tick has no sample
        last.info = step(cueing, requests, inputs, &mut last.command, &mut verdict);
        last.verdict = verdict.0;
        (i_req, i_in) = (i_req + n_req, i_in + n_in);
        row.copy_from_slice(&last.command.row);
    }
    out
}
