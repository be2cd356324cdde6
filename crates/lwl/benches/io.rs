//! Save and load times of model files (encode/decode in memory, and atomic save to disk).
//!
//! The model is LWPR trained on the 2-D cross (seed 1); set `LWL_BENCH_MODEL=path` to time
//! another saved model instead (e.g. the arm7 model of `docs/io.md`).

use criterion::{Criterion, criterion_group, criterion_main};
use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::io::{Encoding, Meta, Model, ModelFile};
use std::hint::black_box;

fn model() -> ModelFile {
    if let Ok(path) = std::env::var("LWL_BENCH_MODEL") {
        return ModelFile::load(std::path::Path::new(&path)).expect("LWL_BENCH_MODEL loads").0;
    }
    let mut bench = CrossBenchmark::new(CrossDim::D2, 1);
    let data = bench.training(500);
    let mut m =
        lwl::LwprParams::new(2, 1).init_d(50.0).init_alpha(250.0).w_gen(0.2).build().unwrap();
    let mut yp = [0.0];
    for _ in 0..20 {
        for i in 0..data.len() {
            m.update(data.xi(i), data.yi(i), &mut yp).unwrap();
        }
    }
    ModelFile { meta: Meta::default_names(2, 1), model: Model::Lwpr(m) }
}

fn io(c: &mut Criterion) {
    let file = model();
    let dir = std::env::temp_dir().join(format!("lwl-bench-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, enc, ext) in [("binary", Encoding::Binary, "lwl"), ("json", Encoding::Json, "json")]
    {
        let bytes = file.to_bytes(enc).unwrap();
        c.bench_function(&format!("encode_{name}"), |b| {
            b.iter(|| black_box(file.to_bytes(enc).unwrap()))
        });
        c.bench_function(&format!("decode_{name}"), |b| {
            b.iter(|| black_box(ModelFile::from_bytes(black_box(&bytes)).unwrap()))
        });
        let path = dir.join(format!("m.{ext}"));
        c.bench_function(&format!("save_atomic_{name}"), |b| b.iter(|| file.save(&path).unwrap()));
        c.bench_function(&format!("load_{name}"), |b| {
            b.iter(|| black_box(ModelFile::load(&path).unwrap()))
        });
    }
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = io
}
criterion_main!(benches);
