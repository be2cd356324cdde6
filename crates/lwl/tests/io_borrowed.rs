//! Saving a model that is not moved into a `ModelFile` (`lwl::io::encode`, `lwl::io::save`,
//! what the Python package uses): the same bytes as `ModelFile`, loadable back into the same
//! model; and the column-name check a binding runs before it saves.

use lwl::io::{self, Encoding, Meta, Model, ModelFile, Persist};
use lwl::learner::Learner;
use lwl::{Error, LwplsParams, LwprParams, LwrParams, RfwrParams};

fn sample(i: usize) -> ([f64; 2], [f64; 1]) {
    let a = ((i as f64) * 0.618_033_988_75).fract() * 2.0 - 1.0;
    let b = ((i as f64) * 0.414_213_562_37).fract() * 2.0 - 1.0;
    ([a, b], [(-10.0 * a * a).exp().max((-50.0 * b * b).exp()) + 0.3 * a * b])
}

fn teach<L: Learner>(mut m: L, n: usize) -> L {
    for i in 0..n {
        let (x, y) = sample(i);
        m.learn(&x, &y).unwrap();
    }
    m.finish_training().unwrap();
    m
}

fn names() -> Meta {
    Meta { input_names: vec!["q1".into(), "q2".into()], output_names: vec!["tau".into()] }
}

/// `encode` gives the bytes of the equivalent `ModelFile` in both encodings, and those
/// bytes load back into an equal model; `save` writes them, by extension.
fn check<T: Persist + Clone>(model: T, wrap: fn(T) -> Model) {
    let meta = names();
    let file = ModelFile { meta: meta.clone(), model: wrap(model.clone()) };
    let dir = std::env::temp_dir().join(format!("lwl-io-borrowed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (enc, ext) in [(Encoding::Json, "json"), (Encoding::Binary, "lwl")] {
        let bytes = io::encode(&meta, &model, enc).unwrap();
        assert_eq!(bytes, file.to_bytes(enc).unwrap(), "{} {enc:?}", T::ALGORITHM);
        let (back, _) = ModelFile::from_bytes(&bytes).unwrap();
        assert_eq!(back, file, "{} {enc:?}", T::ALGORITHM);
        let path = dir.join(format!("{}.{ext}", T::ALGORITHM));
        io::save(&path, &meta, &model).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
    }
    let bad = dir.join("model.bin");
    assert!(matches!(io::save(&bad, &meta, &model), Err(Error::Io { .. })));
    assert!(!bad.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn encode_and_save_match_model_file_for_every_learner() {
    let lwpr = teach(LwprParams::new(2, 1).init_d(30.0).build().unwrap(), 800);
    assert!(lwpr.n_fields()[0] > 3);
    check(lwpr, Model::Lwpr);
    let rfwr = teach(RfwrParams::new(2, 1).init_d(20.0).seed(4).build().unwrap(), 800);
    assert!(rfwr.n_fields() > 3);
    check(rfwr, Model::Rfwr);
    check(teach(LwrParams::new(2, 1).loo_points(100).build().unwrap(), 200), Model::Lwr);
    let lwpls = LwplsParams::new(2, 1).phi(0.3).n_projections(1).loo_points(100);
    check(teach(lwpls.build().unwrap(), 200), Model::Lwpls);
}

#[test]
fn lwpls_reports_its_fit_settings() {
    let m = LwplsParams::new(3, 1).phi(0.25).n_projections(2).build().unwrap();
    assert_eq!((m.phi(), m.n_projections()), (0.25, 2));
    let d = LwplsParams::new(3, 1).build().unwrap();
    assert_eq!((d.phi(), d.n_projections()), (0.5, 0));
}

#[test]
fn meta_check_names_what_is_wrong() {
    let reason = |m: &Meta, n_in, n_out| match m.check(n_in, n_out) {
        Err(Error::Format { reason }) => reason,
        other => panic!("expected a format error, got {other:?}"),
    };
    assert!(names().check(2, 1).is_ok());
    assert!(Meta::default_names(4, 3).check(4, 3).is_ok());
    assert_eq!(reason(&names(), 3, 1), "2 input names for 3 inputs");
    assert_eq!(reason(&names(), 2, 2), "1 output names for 2 outputs");
    let mut twice = names();
    twice.input_names[1] = "q1".into();
    assert_eq!(reason(&twice, 2, 1), "input name \"q1\" appears twice");
    let mut empty = names();
    empty.output_names[0] = String::new();
    assert_eq!(reason(&empty, 2, 1), "output name 0 is empty");
}
