//! Test-only tables built in memory: a synthetic 4-axis table (two regions per axis,
//! deliberately aggressive affine laws, a fallback zone) so that the explicit-MPC path of
//! every axis is exercised without a built table. Shared by the unit tests of `cueing` and
//! `drive`.

use crate::config::{DofLimits, OnlineConfig, HEAVE, SURGE, SWAY, YAW};
use crate::table::{AxisMpc, AxisTable, ModelDofs, Table, Tilt, Tracked};

/// The resolved default config (written by `tools/regen_golden.py`).
pub(crate) const CONFIG: &str = include_str!("../tests/data/default_config.json");

/// One axis: regions `ref ≤ 0` (law K) and `0 ≤ ref ≤ ref_lim/2` (law 1.5·K); the box allows
/// `|ref| ≤ ref_lim`, so `ref > ref_lim/2` falls back.
fn synth_axis(name: &str, lo: &[f64], hi: &[f64], law: &[f64]) -> AxisTable {
    let n = lo.len();
    let n_u = law.len() / (n + 1);
    let two = n == 5;
    let w = n + 1;
    let mut facets = Vec::new();
    let mut region_facet_offsets = vec![0u32];
    for region in 0..2 {
        for i in 0..n {
            let mut up = vec![0.0; w];
            up[i] = 1.0;
            up[n] = if i == n - 1 && region == 0 {
                0.0
            } else if i == n - 1 {
                0.5 * hi[i]
            } else {
                hi[i]
            };
            let mut down = vec![0.0; w];
            down[i] = -1.0;
            down[n] = if i == n - 1 && region == 1 {
                0.0
            } else {
                -lo[i]
            };
            facets.extend(up);
            facets.extend(down);
        }
        region_facet_offsets.push(((region + 1) * 2 * n) as u32);
    }
    let mut laws = law.to_vec();
    laws.extend(law.iter().map(|x| 1.5 * x));
    let mut split = vec![0.0; w];
    split[n - 1] = 1.0;
    let mut axis = AxisTable {
        name: name.into(),
        model: if two {
            ModelDofs::TwoDof
        } else {
            ModelDofs::OneDof
        },
        tracked: if name == "yaw" {
            Tracked::Rate
        } else {
            Tracked::SpecificForce
        },
        tilt: match name {
            "surge" => Some(Tilt::Pitch),
            "sway" => Some(Tilt::Roll),
            _ => None,
        },
        tilt_sign: match name {
            "surge" => -1.0,
            "sway" => 1.0,
            _ => 0.0,
        },
        mpc: AxisMpc {
            sample_time_s: 0.1,
            horizon: 5,
            control_horizon: 2,
            parameter_names: (0..n).map(|i| format!("p{i}")).collect(),
            input_names: (0..n_u).map(|i| format!("u{i}")).collect(),
        },
        n_theta: n,
        n_u,
        n_z: n_u,
        theta_min: lo.to_vec(),
        theta_max: hi.to_vec(),
        tree_depth: 1,
        max_tests: 1 + 2 * n as u32,
        n_constraints: 0,
        h: Vec::new(),
        f_theta: Vec::new(),
        f_lin: Vec::new(),
        a: Vec::new(),
        b: Vec::new(),
        s: Vec::new(),
        region_facet_offsets: region_facet_offsets.into(),
        facets: facets.into(),
        laws: laws.into(),
        region_active_offsets: [0, 0, 0].into(),
        active: [].into(),
        tree_hyperplanes: split.into(),
        tree_children: [-1, -2].into(),
        leaf_offsets: [0, 1, 2].into(),
        leaf_regions: [0, 1].into(),
        box_facets_from: [].into(),
        leaf_facet_skip: [].into(),
        leaf_entries: [].into(),
        region_first_rows: [].into(),
        neighbour_offsets: [].into(),
        neighbours: [].into(),
    };
    axis.derive_index();
    axis
}

pub(crate) fn synth_table() -> Table {
    let config: serde_json::Value = serde_json::from_str(CONFIG).unwrap();
    let cfg = OnlineConfig::from_json(&config).unwrap();
    let l = cfg.limits;
    let r = |i: usize| cfg.cueing[i].reference_limit_m_s2;
    let g = cfg.mpc.gravity_m_s2;
    let two = |lin: DofLimits, tilt: DofLimits, rl: f64| {
        let hi = [lin.pos_max, lin.vel_max, tilt.pos_max, tilt.vel_max, rl];
        let lo = hi.map(|x| -x);
        // u_lin = 2 ref − 0.3 x − 0.8 v; u_tilt = 4 (ref/g − tilt) − 4 rate.
        let law = [
            -0.3,
            -0.8,
            0.0,
            0.0,
            2.0,
            0.0,
            0.0,
            0.0,
            -4.0,
            -4.0,
            4.0 / g,
            0.0,
        ];
        (lo, hi, law)
    };
    let one = |lin: DofLimits, rl: f64| {
        let hi = [lin.pos_max, lin.vel_max, rl];
        (hi.map(|x| -x), hi, [-0.5, -1.0, 2.0, 0.0])
    };
    let (slo, shi, slaw) = two(l.surge, l.pitch, r(SURGE));
    let (ylo, yhi, ylaw) = two(l.sway, l.roll, r(SWAY));
    let (hlo, hhi, hlaw) = one(l.heave, r(HEAVE));
    let (wlo, whi, wlaw) = one(l.yaw, r(YAW));
    Table {
        format_minor: 0,
        producer: "synthetic".into(),
        config_hash: [0; 32],
        config,
        axes: vec![
            synth_axis("surge", &slo, &shi, &slaw),
            synth_axis("sway", &ylo, &yhi, &ylaw),
            synth_axis("heave", &hlo, &hhi, &hlaw),
            synth_axis("yaw", &wlo, &whi, &wlaw),
        ],
    }
}
