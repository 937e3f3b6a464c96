//! One simulated 640×480 frame rendered (ray casting plus sensor noise), one core. Issue #3
//! target: at most 15 ms.
#![allow(missing_docs)]

use cartomatic_sim::{Renderer, SimConfig, Simulation};
use criterion::{Criterion, criterion_group, criterion_main};

fn render(c: &mut Criterion) {
    let sim = Simulation::new(1, &SimConfig::default());
    let mut renderer = Renderer::default();
    let mut group = c.benchmark_group("sim");
    group.sample_size(20);
    for (r, t) in [(0usize, 30.0f32), (4, 45.0)] {
        group.bench_function(format!("render_r{}_t{}", r + 1, t), |b| {
            b.iter(|| sim.frame_with(&mut renderer, r, std::hint::black_box(t)))
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
