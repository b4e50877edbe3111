//! `_core.Hexapod`: the hexapod inverse kinematics and the workspace proof.

use mca_core::kinematics::workspace::{self, ActuatorLimits, DofBox, Verdict, Witness};
use mca_core::kinematics::{ActuatorGuard, Actuators, Hexapod, ACTUATORS};
use numpy::ndarray::Array2;
use numpy::{PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{input, to_py};

type Joints = [[f64; 3]; ACTUATORS];

fn joints(name: &str, rows: Vec<[f64; 3]>) -> PyResult<Joints> {
    rows.try_into().map_err(|rows: Vec<[f64; 3]>| {
        input(format!(
            "platform.hexapod.{name}: 6 points needed, got {}",
            rows.len()
        ))
    })
}

fn pose_rows<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>) -> PyResult<&'a [f64]> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] != 6 {
        return Err(input(format!(
            "{name} must have shape (n, 6) [x, y, z, roll, pitch, yaw], got {shape:?}"
        )));
    }
    a.as_slice()
        .map_err(|_| input(format!("{name} must be a C-contiguous float64 array")))
}

/// `(verdict, actuator, pose, rate, value)`: verdict "proven" | "violated" | "unproven".
type VerdictTuple = (&'static str, Option<(usize, [f64; 6], [f64; 6], f64)>);

fn verdict_tuple(v: Verdict) -> VerdictTuple {
    let w = |w: Witness| Some((w.actuator, w.pose, w.rate, w.value));
    match v {
        Verdict::Proven => ("proven", None),
        Verdict::Violated(x) => ("violated", w(x)),
        Verdict::Unproven(x) => ("unproven", w(x)),
    }
}

/// A hexapod geometry with its actuator limits.
#[pyclass(module = "mca_server._core", name = "Hexapod", frozen)]
pub struct PyHexapod {
    hex: Hexapod,
    limits: ActuatorLimits,
}

impl PyHexapod {
    /// A runtime guard of this hexapod (for the data plane).
    pub(crate) fn guard(&self) -> ActuatorGuard {
        ActuatorGuard::new(self.hex.clone(), self.limits)
    }
}

#[pymethods]
impl PyHexapod {
    #[new]
    #[pyo3(signature = (base_joints, platform_joints, neutral_height_m, length_min_m, length_max_m, velocity_m_s, rails_x = false, rails_y = false))]
    #[allow(clippy::too_many_arguments)] // the config's keys, one each
    fn new(
        base_joints: Vec<[f64; 3]>,
        platform_joints: Vec<[f64; 3]>,
        neutral_height_m: f64,
        length_min_m: f64,
        length_max_m: f64,
        velocity_m_s: f64,
        rails_x: bool,
        rails_y: bool,
    ) -> PyResult<Self> {
        let hex = Hexapod::new(
            joints("base_joints", base_joints)?,
            joints("platform_joints", platform_joints)?,
            neutral_height_m,
            [rails_x, rails_y],
        )
        .map_err(to_py)?;
        Ok(PyHexapod {
            hex,
            limits: ActuatorLimits {
                length_min_m,
                length_max_m,
                velocity_m_s,
            },
        })
    }

    /// Lengths (m) and length rates (m/s) `(n, 6)` of poses and pose rates `(n, 6)`.
    #[allow(clippy::type_complexity)] // two arrays
    fn actuators<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        rates: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let (q, v) = (pose_rows("poses", &poses)?, pose_rows("rates", &rates)?);
        if q.len() != v.len() {
            return Err(input("poses and rates must have the same number of rows"));
        }
        let n = q.len() / 6;
        let (mut lengths, mut speeds) = (vec![0.0; n * 6], vec![0.0; n * 6]);
        let mut out = Actuators::default();
        for k in 0..n {
            let pose: [f64; 6] = std::array::from_fn(|j| q[6 * k + j]);
            let rate: [f64; 6] = std::array::from_fn(|j| v[6 * k + j]);
            self.hex.solve(&pose, &rate, &mut out);
            lengths[6 * k..6 * k + 6].copy_from_slice(&out.length_m);
            speeds[6 * k..6 * k + 6].copy_from_slice(&out.rate_m_s);
        }
        let to = |flat: Vec<f64>| {
            Array2::from_shape_vec((n, 6), flat)
                .map(|a| PyArray2::from_owned_array(py, a))
                .map_err(|e| input(e.to_string()))
        };
        Ok((to(lengths)?, to(speeds)?))
    }

    /// Prove that every pose `|q_j| <= pose_half_j` and rate `|q̇_j| <= rate_half_j` (m, rad,
    /// m/s, rad/s) keeps every actuator within its limits; GIL released.
    fn prove(
        &self,
        py: Python<'_>,
        pose_half: [f64; 6],
        rate_half: [f64; 6],
    ) -> PyResult<VerdictTuple> {
        let bx = DofBox {
            pose: pose_half,
            rate: rate_half,
        };
        let v = py
            .detach(|| workspace::prove(&self.hex, &self.limits, &bx))
            .map_err(to_py)?;
        Ok(verdict_tuple(v))
    }

    /// The largest box with the proportions of `(pose_half, rate_half)` that `prove` proves
    /// (rails axes kept), as `(pose_half, rate_half)`; GIL released.
    fn largest_box(
        &self,
        py: Python<'_>,
        pose_half: [f64; 6],
        rate_half: [f64; 6],
    ) -> PyResult<([f64; 6], [f64; 6])> {
        let shape = DofBox {
            pose: pose_half,
            rate: rate_half,
        };
        let bx = py
            .detach(|| workspace::largest_box(&self.hex, &self.limits, &shape))
            .map_err(to_py)?;
        Ok((bx.pose, bx.rate))
    }

    /// `(upper, reached)`: a sound upper bound on the largest actuator speed over the box and
    /// the largest speed found at a pose and rate inside it (m/s); GIL released.
    fn speed_bound(
        &self,
        py: Python<'_>,
        pose_half: [f64; 6],
        rate_half: [f64; 6],
    ) -> PyResult<(f64, f64)> {
        let (upper, best) = py
            .detach(|| workspace::rate_bound(&self.hex, &pose_half, &rate_half))
            .map_err(to_py)?;
        Ok((upper, best.value))
    }
}
