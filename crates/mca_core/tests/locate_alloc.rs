//! The hot path allocates nothing: `locate`, `evaluate_into`, `law_into`, `clamp_to_box` and
//! `locate_sequential` are run under a counting global allocator.
mod alloc_counter;
mod writer;

use mca_core::table::Table;
use writer::{encode, synthetic, Rng, Synth};

use alloc_counter::counting;

#[test]
fn point_location_and_law_do_not_allocate() {
    for (n_theta, n_u, gap) in [(5, 2, 0.0), (3, 1, 0.2), (4, 2, 0.0)] {
        let x = synthetic(Synth {
            n_theta,
            n_u,
            depth: 5,
            p_coarse: 0.2,
            gap,
            seed: 4,
        });
        let table = Table::from_bytes(&encode(&[x])).expect("valid");
        let ax = &table.axes[0];
        // Everything the loop needs is allocated before counting starts.
        let mut rng = Rng(1);
        let points: Vec<Vec<f64>> = (0..500)
            .map(|_| (0..n_theta).map(|_| rng.uniform(-4.0, 5.0)).collect())
            .collect();
        let mut theta = vec![0.0; n_theta];
        let mut u = vec![0.0; n_u];
        let mut checksum = 0.0;
        let ((), allocs) = counting(|| {
            for p in &points {
                theta.copy_from_slice(p);
                ax.clamp_to_box(&mut theta);
                let loc = ax.evaluate_into(&theta, &mut u);
                let seq = ax.locate_sequential(&theta);
                ax.law_into(seq.region as usize, &theta, &mut u);
                checksum += u[0] + f64::from(loc.tests) + f64::from(ax.locate(&theta).region);
            }
        });
        assert!(checksum.is_finite());
        assert_eq!(allocs, 0, "the hot path allocated (n_theta = {n_theta})");
    }
}
