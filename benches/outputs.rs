//! The cost of one output's trace row (push, append, sync) after 10^2 and after 10^5
//! earlier outputs: `cargo bench --bench outputs`. The trace is appended, not rewritten, so
//! the two agree (with a rewrite the second would be about a thousand times the first).

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use demix::io::trace::{Counters, Trace};
use demix::physics::domains::Coarsening;
use demix::physics::lattice::Lattice;
use demix::physics::observe::Observables;
use demix::physics::thermo::Fluid;

fn trace_row(c: &mut Criterion) {
    let mut g = c.benchmark_group("trace_output");
    g.sample_size(20);
    for before in [100usize, 100_000] {
        let dir = tempfile::TempDir::new().expect("temporary directory");
        let path = dir.path().join("trace.csv");
        let mut trace = Trace::new(&[], false);
        let o = Observables::default();
        let k = Counters::default();
        // A row with every coarsening cell filled.
        let lat = Lattice {
            dim: 2,
            n: 16,
            side: 90.0,
        };
        let x: Vec<f64> = (0..lat.len())
            .map(|j| 0.3 + 0.4 * ((j % 7) as f64 / 7.0))
            .collect();
        let fluid = Fluid::new(2, 0.3, 1.0, 0.0, 9.49, 0.06);
        let co = Coarsening::of(&lat, &fluid, &x, 0.6);
        for i in 0..before {
            trace.push(i as f64, &o, &co, &k, &[]);
        }
        trace.write(&path).expect("first write");
        let mut t = before as f64;
        g.bench_with_input(BenchmarkId::from_parameter(before), &before, |b, _| {
            b.iter(|| {
                t += 1.0;
                trace.push(black_box(t), &o, &co, &k, &[]);
                trace.write(&path).expect("append");
            })
        });
    }
    g.finish();
}

criterion_group!(benches, trace_row);
criterion_main!(benches);
