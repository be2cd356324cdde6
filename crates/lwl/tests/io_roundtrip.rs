//! Saving and loading lwl's own format: bit-identical predictions, identical continued
//! learning, and typed errors (never panics) on damaged or hostile files.

use lwl::io::{Encoding, FileKind, Meta, Model, ModelFile};
use lwl::lwpr::Prediction;
use lwl::{Error, Kernel, Lwpr, LwprParams};
use proptest::prelude::*;

/// A deterministic stream of samples of the cross function (plus a second output).
fn sample(i: usize) -> ([f64; 2], [f64; 2]) {
    let a = ((i as f64) * 0.618_033_988_75).fract() * 2.0 - 1.0;
    let b = ((i as f64) * 0.414_213_562_37).fract() * 2.0 - 1.0;
    let y0 =
        (-10.0 * a * a).exp().max((-50.0 * b * b).exp()).max(1.25 * (-5.0 * (a * a + b * b)).exp());
    ([a, b], [y0, a * b + 0.5 * a])
}

fn train(params: LwprParams, from: usize, n: usize, model: &mut Lwpr) -> Vec<f64> {
    let _ = params;
    let mut out = Vec::new();
    let mut yp = [0.0; 2];
    for i in from..from + n {
        let (x, y) = sample(i);
        model.update(&x, &y, &mut yp).unwrap();
        out.extend_from_slice(&yp);
    }
    out
}

fn configs() -> Vec<(&'static str, LwprParams)> {
    let base = LwprParams::new(2, 2).init_d(40.0).init_alpha(100.0).w_gen(0.2);
    vec![
        ("diagonal", base.clone()),
        ("full", base.clone().diag_only(false)),
        ("meta", base.clone().meta(true)),
        ("bisquare", base.clone().kernel(Kernel::BiSquare).init_d(10.0)),
        ("normalised", base.clone().norm_in(vec![0.5, 2.0]).norm_out(vec![3.0, 0.25])),
        ("direction_terms", base.direction_terms(true).max_projections(2)),
    ]
}

fn file_of(model: Lwpr) -> ModelFile {
    ModelFile {
        meta: Meta {
            input_names: vec!["a".into(), "b".into()],
            output_names: vec!["p".into(), "q".into()],
        },
        model: Model::Lwpr(model),
    }
}

fn lwpr(f: &ModelFile) -> &Lwpr {
    match &f.model {
        Model::Lwpr(m) => m,
        _ => unreachable!("only LWPR here"),
    }
}

fn lwpr_mut(f: &mut ModelFile) -> &mut Lwpr {
    match &mut f.model {
        Model::Lwpr(m) => m,
        _ => unreachable!("only LWPR here"),
    }
}

#[test]
fn every_encoding_predicts_bit_identically_and_keeps_learning_identically() {
    for (name, params) in configs() {
        let mut model = params.clone().build().unwrap();
        train(params.clone(), 0, 3000, &mut model);
        assert!(model.n_fields().iter().all(|&k| k > 3), "{name}: too few fields to be a test");
        let original = file_of(model);
        for enc in [Encoding::Json, Encoding::Binary] {
            let bytes = original.to_bytes(enc).unwrap();
            let (mut back, kind) = ModelFile::from_bytes(&bytes).unwrap();
            assert_eq!(kind, if enc == Encoding::Json { FileKind::Json } else { FileKind::Binary });
            assert_eq!(back, original, "{name} {enc:?}: state differs after the round trip");
            let (a, b) = (lwpr(&original), lwpr(&back));
            let (mut pa, mut pb) = (Prediction::new(2, 2), Prediction::new(2, 2));
            for i in 0..300 {
                let x = [(i % 20) as f64 / 9.5 - 1.05, (i / 20) as f64 / 7.0 - 1.05];
                let (mut ya, mut yb) = ([0.0; 2], [0.0; 2]);
                a.predict(&x, &mut ya).unwrap();
                b.predict(&x, &mut yb).unwrap();
                assert_eq!(ya.map(f64::to_bits), yb.map(f64::to_bits), "{name} {enc:?} at {x:?}");
                a.predict_detailed(&x, &mut pa).unwrap();
                b.predict_detailed(&x, &mut pb).unwrap();
                assert_eq!(pa, pb, "{name} {enc:?}: detailed prediction at {x:?}");
            }
            // Continued learning: identical online predictions and identical states.
            let mut cont = original.clone();
            let ya = train(params.clone(), 3000, 700, lwpr_mut(&mut cont));
            let yb = train(params.clone(), 3000, 700, lwpr_mut(&mut back));
            assert_eq!(
                ya.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                yb.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{name} {enc:?}: online predictions diverge"
            );
            assert_eq!(cont, back, "{name} {enc:?}: states diverge after 700 more updates");
        }
    }
}

#[test]
fn save_and_load_by_extension() {
    let dir = std::env::temp_dir().join(format!("lwl-io-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let params = LwprParams::new(2, 2).init_d(40.0);
    let mut model = params.clone().build().unwrap();
    train(params, 0, 500, &mut model);
    let f = file_of(model);
    for name in ["m.json", "m.lwl"] {
        let p = dir.join(name);
        f.save(&p).unwrap();
        let (back, kind) = ModelFile::load(&p).unwrap();
        assert_eq!(back, f);
        assert_eq!(kind == FileKind::Json, name.ends_with(".json"));
    }
    assert!(std::fs::read(dir.join("m.json")).unwrap().starts_with(b"{\"magic\":\"lwl-model\""));
    assert!(f.save(&dir.join("m.txt")).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn valid(enc: Encoding) -> Vec<u8> {
    let params = LwprParams::new(2, 2).init_d(40.0).w_gen(0.2);
    let mut model = params.clone().build().unwrap();
    train(params, 0, 400, &mut model);
    file_of(model).to_bytes(enc).unwrap()
}

fn reason(bytes: &[u8]) -> String {
    match ModelFile::from_bytes(bytes) {
        Err(Error::Format { reason }) => reason,
        Err(other) => other.to_string(),
        Ok(_) => panic!("damaged file was accepted"),
    }
}

#[test]
fn damaged_binary_files_name_what_is_wrong() {
    let good = valid(Encoding::Binary);
    let mut b = good.clone();
    b[9] = 7;
    assert!(reason(&b).contains("version"));
    let mut b = good.clone();
    let last = b.len() - 1;
    b[last] ^= 1;
    assert!(reason(&b).contains("checksum"));
    assert!(reason(&good[..good.len() - 3]).contains("truncated"));
    let mut b = good.clone();
    b.push(0);
    assert!(reason(&b).contains("truncated or padded"));
    assert!(
        reason(b"LWLMODE").contains("not a model file") || reason(b"LWLMODE").contains("magic")
    );
}

/// Re-encodes a binary file after `edit` changed its payload, with a fresh length and checksum,
/// so that the decoder (not the checksum) has to catch the fault.
fn reseal(payload: &[u8]) -> Vec<u8> {
    let mut out = b"LWLMODEL".to_vec();
    out.extend_from_slice(&lwl::io::FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast_hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// CRC-32 (IEEE, reflected, polynomial 0xEDB88320), written out here so the test does not
/// lean on the implementation it checks.
fn crc32fast_hash(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn resealed_hostile_payloads_are_rejected_without_panicking() {
    let good = valid(Encoding::Binary);
    let payload = &good[24..];
    // The hand-written CRC agrees with the file's.
    assert_eq!(&reseal(payload)[..], &good[..]);
    // An unknown algorithm.
    let mut p = payload.to_vec();
    p[1] = b'x'; // "lwpr" → "lxpr"
    assert!(reason(&reseal(&p)).contains("unknown algorithm"));
    // Every single-byte change and every truncation of the payload, resealed: an error or a
    // model that passed full validation, never a panic.
    // Every byte of the head and parameters, then a stride through the fields (keeps the
    // test within a few seconds).
    let positions: Vec<usize> = (0..payload.len()).filter(|i| *i < 1500 || i % 13 == 0).collect();
    let mut accepted = 0;
    for &i in &positions {
        for delta in [1u8, 0x80, 0xff] {
            let mut q = payload.to_vec();
            q[i] = q[i].wrapping_add(delta);
            if ModelFile::from_bytes(&reseal(&q)).is_ok() {
                accepted += 1;
            }
        }
    }
    for len in (0..payload.len()).filter(|i| *i < 1500 || i % 13 == 0) {
        assert!(ModelFile::from_bytes(&reseal(&payload[..len])).is_err(), "truncated to {len}");
    }
    // Most changes hit a length, a count or a range check; those that survive change a
    // float into another valid float.
    let tried = 3 * positions.len();
    assert!(accepted < tried, "{accepted} of {tried} accepted");
}

#[test]
fn hostile_lengths_do_not_allocate_beyond_the_file() {
    // A payload claiming 2^62 input names: postcard sees fewer bytes than that and serde
    // does not preallocate; decoding fails at the end of the data.
    let mut p = Vec::new();
    p.push(4);
    p.extend_from_slice(b"lwpr");
    p.extend_from_slice(&[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x3f]);
    assert!(ModelFile::from_bytes(&reseal(&p)).is_err());
    // Parameters claiming a billion inputs with short normalisation vectors.
    let json = String::from_utf8(valid(Encoding::Json)).unwrap();
    let hostile = json.replacen("\"n_in\":2", "\"n_in\":1000000000", 1);
    assert!(reason(hostile.as_bytes()).contains("n_in"));
    // Huge but consistent dimensions are refused by the memory budget, not attempted.
    let n = 20_000;
    let ones = vec!["1.0"; n].join(",");
    let hostile = json.replacen("\"n_in\":2", &format!("\"n_in\":{n}"), 1).replacen(
        "\"norm_in\":[1.0,1.0]",
        &format!("\"norm_in\":[{ones}]"),
        1,
    );
    assert!(reason(hostile.as_bytes()).contains("memory"), "{}", reason(hostile.as_bytes()));
}

/// Version 1 (before `cv_folds`, `reference_steps`, `bounded_steps`): its JSON files load
/// with those parameters at their defaults, and without the two flags an LWPR model has the
/// guarded rules it was trained with (the default then); its binary files are refused by name.
#[test]
fn version_1_json_loads_and_version_1_binary_is_refused_by_name() {
    let params = LwprParams::new(2, 2).init_d(40.0).w_gen(0.2).steps(lwl::lwpr::Steps::Guarded);
    let mut model = params.clone().build().unwrap();
    train(params, 0, 400, &mut model);
    let json = String::from_utf8(file_of(model).to_bytes(Encoding::Json).unwrap()).unwrap();
    let old = json
        .replacen("\"format_version\":4", "\"format_version\":1", 1)
        .replacen("\"bounded_steps\":false,", "", 1)
        .replacen("\"reference_steps\":false,", "", 1);
    assert!(old.contains("\"format_version\":1") && !old.contains("bounded_steps"));
    // Loaded and written again, it is the current file byte for byte.
    assert!(!old.contains("reference_steps"));
    let (loaded, _) = ModelFile::from_bytes(old.as_bytes()).unwrap();
    assert_eq!(String::from_utf8(loaded.to_bytes(Encoding::Json).unwrap()).unwrap(), json);
    let mut bin = valid(Encoding::Binary);
    bin[8..12].copy_from_slice(&1u32.to_le_bytes());
    let r = reason(&bin);
    assert!(r.contains("binary format version 1") && r.contains("earlier lwl"), "{r}");
}

/// An RFWR file of format `version`, written by `old_json` from the current JSON text of a
/// model built from `params`: it loads, `check` holds for the loaded model, and it goes on
/// learning as the original does. Its binary files are refused by name, while the binary
/// layouts of the other learners did not change and their files of `version` still load.
fn old_rfwr_json_loads_and_its_binary_is_refused(
    params: RfwrParams,
    version: u32,
    old_json: impl Fn(&str) -> String,
    check: impl Fn(&lwl::rfwr::Rfwr),
) {
    let mut model = Model::Rfwr(params.build().unwrap());
    teach(&mut model, 0, 1500, false);
    let file = other_file(model);
    let json = String::from_utf8(file.to_bytes(Encoding::Json).unwrap()).unwrap();
    let old = old_json(&json).replacen(
        &format!("\"format_version\":{}", lwl::io::FORMAT_VERSION),
        &format!("\"format_version\":{version}"),
        1,
    );
    assert!(old.contains(&format!("\"format_version\":{version}")));
    let (mut loaded, _) = ModelFile::from_bytes(old.as_bytes()).unwrap();
    let Model::Rfwr(m) = &loaded.model else { unreachable!() };
    check(m);
    let mut original = file;
    assert_eq!(
        teach(&mut loaded.model, 1500, 300, false),
        teach(&mut original.model, 1500, 300, false)
    );
    let mut bin = original.to_bytes(Encoding::Binary).unwrap();
    bin[8..12].copy_from_slice(&version.to_le_bytes());
    let r = reason(&bin);
    assert!(r.contains(&format!("binary format version {version}")) && r.contains("rfwr"), "{r}");
    let mut lwpr_bin = valid(Encoding::Binary);
    lwpr_bin[8..12].copy_from_slice(&version.to_le_bytes());
    assert!(ModelFile::from_bytes(&lwpr_bin).is_ok());
}

/// Version 2 (before RFWR's `transient_damping` and `e_fit`): an RFWR JSON file loads with
/// the damping off and `e_fit = 0`, so the model goes on learning exactly as that build's
/// did (the damping ignores `e_fit`).
#[test]
fn version_2_rfwr_json_loads_undamped_and_its_binary_is_refused_by_name() {
    let params = RfwrParams::new(2, 2).init_d(25.0).seed(7).transient_damping(false);
    let strip = |json: &str| {
        let old = without_e_fit(&json.replacen("\"transient_damping\":false,", "", 1));
        let old = old.replacen("\"trace_penalty\":false,", "", 1);
        assert!(!old.contains("transient_damping") && !old.contains("e_fit"));
        old
    };
    old_rfwr_json_loads_and_its_binary_is_refused(params, 2, strip, |m| {
        assert!(!m.params().transient_damping);
        assert!(m.fields().iter().all(|f| f.e_fit == 0.0));
    });
}

/// Version 3 (before RFWR's `trace_penalty`): an RFWR JSON file loads with eq. 12's penalty.
#[test]
fn version_3_rfwr_json_loads_with_eq12s_penalty_and_its_binary_is_refused_by_name() {
    let params = RfwrParams::new(2, 2).init_d(25.0).seed(3);
    let strip = |json: &str| {
        let old = json.replacen("\"trace_penalty\":false,", "", 1);
        assert!(!old.contains("trace_penalty"));
        old
    };
    old_rfwr_json_loads_and_its_binary_is_refused(params, 3, strip, |m| {
        assert!(!m.params().trace_penalty);
    });
}

/// Removes every `"e_fit":<number>,` member of a JSON text.
fn without_e_fit(json: &str) -> String {
    let mut out = String::with_capacity(json.len());
    let mut rest = json;
    while let Some(i) = rest.find("\"e_fit\":") {
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        let end = after.find(',').expect("e_fit is followed by another member");
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    out
}

#[test]
fn damaged_json_files_are_rejected() {
    let json = String::from_utf8(valid(Encoding::Json)).unwrap();
    for (from, to, expect) in [
        ("\"lwl-model\"", "\"lwl-modem\"", "magic"),
        ("\"format_version\":4", "\"format_version\":5", "version"),
        ("\"format_version\":4", "\"format_version\":0", "version"),
        ("\"algorithm\":\"lwpr\"", "\"algorithm\":\"lwpq\"", "unknown algorithm"),
        ("\"w_gen\":0.2", "\"w_gen\":1.2", "w_gen"),
        ("\"input_names\":[\"a\",\"b\"]", "\"input_names\":[\"a\"]", "names"),
        ("\"input_names\":[\"a\",\"b\"]", "\"input_names\":[\"a\",\"a\"]", "twice"),
        ("\"lambda\":", "\"lambda\":-", "lambda"),
        ("\"c\":[", "\"c\":[1e999,", "out of range"),
    ] {
        assert!(json.contains(from), "fixture lacks {from}");
        let bad = json.replacen(from, to, 1);
        let r = reason(bad.as_bytes());
        assert!(r.contains(expect), "{from} -> {to}: {r}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn truncated_or_flipped_binary_files_are_errors(cut in 0usize..1_000_000, at in 0usize..1_000_000, bit in 0u8..8) {
        let good = valid(Encoding::Binary);
        let cut = cut % good.len();
        prop_assert!(ModelFile::from_bytes(&good[..cut]).is_err());
        let mut b = good.clone();
        let at = at % b.len();
        b[at] ^= 1 << bit;
        prop_assert!(ModelFile::from_bytes(&b).is_err());
    }

    #[test]
    fn truncated_json_is_an_error_and_flipped_json_never_panics(cut in 0usize..1_000_000, at in 0usize..1_000_000, bit in 0u8..8) {
        let good = valid(Encoding::Json);
        let cut = cut % good.len();
        prop_assert!(ModelFile::from_bytes(&good[..cut]).is_err());
        let mut b = good.clone();
        let at = at % b.len();
        b[at] ^= 1 << bit;
        // A flipped digit can leave a valid model (JSON has no checksum); it must then have
        // passed every check.
        if let Ok((f, _)) = ModelFile::from_bytes(&b) {
            prop_assert!(f.to_bytes(Encoding::Json).is_ok());
        }
    }
}

/// Writes the seed corpus of the `load_lwl` fuzz target (`cargo test -- --ignored`).
#[test]
#[ignore]
fn write_fuzz_corpus() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/load_lwl");
    std::fs::create_dir_all(&dir).unwrap();
    let params = LwprParams::new(2, 2).init_d(10.0).w_gen(0.2);
    let mut model = params.clone().build().unwrap();
    train(params, 0, 60, &mut model);
    let f = file_of(model);
    std::fs::write(dir.join("small.json"), f.to_bytes(Encoding::Json).unwrap()).unwrap();
    std::fs::write(dir.join("small.lwl"), f.to_bytes(Encoding::Binary).unwrap()).unwrap();
    for (name, f) in small_others() {
        std::fs::write(dir.join(format!("seed-{name}.json")), f.to_bytes(Encoding::Json).unwrap())
            .unwrap();
        std::fs::write(dir.join(format!("seed-{name}.lwl")), f.to_bytes(Encoding::Binary).unwrap())
            .unwrap();
    }
}

// ---- RFWR, LWR and LWPLS ----

use lwl::rfwr::Prediction as RfwrPrediction;
use lwl::{LwplsParams, LwrParams, RfwrParams};

/// Learns samples `from..from + n` through the common interface (memory learners then
/// freeze their metric and select `h`); returns RFWR's online predictions.
fn teach(model: &mut Model, from: usize, n: usize, finish: bool) -> Vec<u64> {
    let mut out = Vec::new();
    for i in from..from + n {
        let (x, y) = sample(i);
        if let Model::Rfwr(m) = model {
            let mut yp = [0.0; 2];
            m.update(&x, &y, &mut yp).unwrap();
            out.extend(yp.map(f64::to_bits));
        } else {
            model.learner_mut().learn(&x, &y).unwrap();
        }
    }
    if finish {
        model.learner_mut().finish_training().unwrap();
    }
    out
}

/// Each configuration: a trained model, and whether `finish_training` belongs to its
/// learning (the memory learners).
fn other_configs() -> Vec<(&'static str, Model, bool)> {
    let rfwr = RfwrParams::new(2, 2).init_d(25.0).seed(7);
    let lwr = LwrParams::new(2, 2).loo_points(150).seed(3);
    let lwpls = LwplsParams::new(2, 2).loo_points(150);
    let mut out = vec![
        ("rfwr_diag", Model::Rfwr(rfwr.clone().build().unwrap()), false),
        ("rfwr_full", Model::Rfwr(rfwr.clone().diag_only(false).build().unwrap()), false),
        (
            "rfwr_ridge_meta",
            Model::Rfwr(
                rfwr.clone().update_ridge(true).init_ridge(0.1).meta(true).build().unwrap(),
            ),
            false,
        ),
        (
            "rfwr_normalised",
            Model::Rfwr(rfwr.norm_in(vec![0.5, 2.0]).norm_out(vec![3.0, 0.25]).build().unwrap()),
            false,
        ),
        ("lwr", Model::Lwr(lwr.clone().build().unwrap()), true),
        ("lwr_descent", Model::Lwr(lwr.clone().loo_descent(2).build().unwrap()), true),
        (
            "lwr_brute_ridge0",
            Model::Lwr(
                lwr.clone().index(lwl::local_params::IndexMode::Brute).ridge(0.0).build().unwrap(),
            ),
            true,
        ),
        ("lwr_unfinished", Model::Lwr(lwr.build().unwrap()), false),
        ("lwpls", Model::Lwpls(lwpls.clone().build().unwrap()), true),
        (
            "lwpls_fixed",
            Model::Lwpls(lwpls.n_projections(1).norm_out(vec![2.0, 0.5]).build().unwrap()),
            true,
        ),
    ];
    for (name, model, finish) in &mut out {
        let n = if name.starts_with("rfwr") { 2500 } else { 400 };
        teach(model, 0, n, *finish);
        // A few samples after finishing: a brute-force tail after the k-d tree.
        teach(model, n, 30, false);
        if let Model::Rfwr(m) = model {
            assert!(m.n_fields() > 3, "{name}: too few fields to be a test");
        }
    }
    out
}

fn other_file(model: Model) -> ModelFile {
    ModelFile {
        meta: Meta {
            input_names: vec!["a".into(), "b".into()],
            output_names: vec!["p".into(), "q".into()],
        },
        model,
    }
}

/// Every kind of prediction the learner offers, as bits.
fn predictions(model: &Model, x: &[f64; 2]) -> Vec<u64> {
    let mut out = Vec::new();
    let mut y = [0.0; 2];
    model.learner().predict(x, &mut y).unwrap();
    out.extend(y.map(f64::to_bits));
    match model {
        Model::Rfwr(m) => {
            let mut p = RfwrPrediction::new(2, 2);
            m.predict_full(x, &mut p).unwrap();
            for v in [&p.y, &p.confidence, &p.slope, &p.jacobian] {
                out.extend(v.iter().map(|a| a.to_bits()));
            }
        }
        Model::Lwr(m) => {
            let mut slope = [0.0; 4];
            m.predict_full(x, &mut y, &mut slope).unwrap();
            out.extend(y.iter().chain(&slope).map(|a| a.to_bits()));
        }
        Model::Lwpls(m) => {
            let mut slope = [0.0; 4];
            m.predict_full(x, &mut y, &mut slope).unwrap();
            out.extend(y.iter().chain(&slope).map(|a| a.to_bits()));
        }
        _ => unreachable!("LWPR is tested above"),
    }
    out
}

#[test]
fn rfwr_lwr_lwpls_round_trip_bit_identically_and_keep_learning_identically() {
    for (name, model, finish) in other_configs() {
        let original = other_file(model);
        for enc in [Encoding::Json, Encoding::Binary] {
            let bytes = original.to_bytes(enc).unwrap();
            let (mut back, _) = ModelFile::from_bytes(&bytes).unwrap();
            assert_eq!(back, original, "{name} {enc:?}: state differs after the round trip");
            assert_eq!(back.to_bytes(enc).unwrap(), bytes, "{name} {enc:?}: re-encoding differs");
            for i in 0..150 {
                let x = [(i % 15) as f64 / 7.0 - 1.05, (i / 15) as f64 / 4.5 - 1.05];
                assert_eq!(
                    predictions(&original.model, &x),
                    predictions(&back.model, &x),
                    "{name} {enc:?} at {x:?}"
                );
            }
            let mut cont = original.clone();
            let ya = teach(&mut cont.model, 5000, 300, finish);
            let yb = teach(&mut back.model, 5000, 300, finish);
            assert_eq!(ya, yb, "{name} {enc:?}: online predictions diverge");
            assert_eq!(cont, back, "{name} {enc:?}: states diverge after 300 more samples");
        }
    }
}

/// A loaded (possibly damaged but accepted) model must survive use.
fn exercise(mut f: ModelFile) {
    let mut y = [0.0; 2];
    for i in 0..20 {
        let (x, t) = sample(9000 + i);
        let _ = f.model.learner().predict(&x, &mut y);
        predictions_lenient(&f.model, &x);
        let _ = f.model.learner_mut().learn(&x, &t);
    }
    let _ = f.model.learner_mut().finish_training();
    let _ = f.model.learner().predict(&[0.1, 0.2], &mut y);
}

fn predictions_lenient(model: &Model, x: &[f64; 2]) {
    let mut y = [0.0; 2];
    let mut slope = [0.0; 4];
    match model {
        Model::Rfwr(m) => {
            let _ = m.predict_full(x, &mut RfwrPrediction::new(2, 2));
        }
        Model::Lwr(m) => {
            let _ = m.predict_full(x, &mut y, &mut slope);
        }
        Model::Lwpls(m) => {
            let _ = m.predict_full(x, &mut y, &mut slope);
        }
        _ => {}
    }
}

fn small_others() -> Vec<(&'static str, ModelFile)> {
    let mut rfwr =
        Model::Rfwr(RfwrParams::new(2, 2).init_d(25.0).diag_only(false).build().unwrap());
    teach(&mut rfwr, 0, 300, false);
    let mut lwr = Model::Lwr(LwrParams::new(2, 2).loo_points(40).build().unwrap());
    teach(&mut lwr, 0, 40, true);
    teach(&mut lwr, 40, 3, false);
    let mut lwpls = Model::Lwpls(LwplsParams::new(2, 2).loo_points(40).build().unwrap());
    teach(&mut lwpls, 0, 40, true);
    vec![("rfwr", other_file(rfwr)), ("lwr", other_file(lwr)), ("lwpls", other_file(lwpls))]
}

#[test]
fn damaged_rfwr_lwr_lwpls_files_are_errors_or_usable_models() {
    for (name, f) in small_others() {
        let good = f.to_bytes(Encoding::Binary).unwrap();
        let payload = &good[24..];
        // Truncations: always an error.
        for len in (0..payload.len()).filter(|i| *i < 600 || i % 7 == 0) {
            assert!(ModelFile::from_bytes(&reseal(&payload[..len])).is_err(), "{name}: cut {len}");
            assert!(ModelFile::from_bytes(&good[..24 + len]).is_err(), "{name}: raw cut {len}");
        }
        // Byte changes behind a fresh checksum: an error or a model that validates and can
        // be used without panicking.
        let mut accepted = 0;
        let positions: Vec<usize> =
            (0..payload.len()).filter(|i| *i < 600 || i % 11 == 0).collect();
        for &i in &positions {
            for delta in [1u8, 0x80, 0xff] {
                let mut q = payload.to_vec();
                q[i] = q[i].wrapping_add(delta);
                if let Ok((f, _)) = ModelFile::from_bytes(&reseal(&q)) {
                    accepted += 1;
                    exercise(f);
                }
            }
        }
        assert!(accepted < 3 * positions.len(), "{name}: every change accepted");
        // JSON: truncation is an error; a flipped bit is an error or a usable model.
        let json = f.to_bytes(Encoding::Json).unwrap();
        for cut in (0..json.len()).step_by(53) {
            assert!(ModelFile::from_bytes(&json[..cut]).is_err(), "{name}: JSON cut {cut}");
        }
        for at in (0..json.len()).step_by(17) {
            let mut b = json.clone();
            b[at] ^= 1 << (at % 8);
            if let Ok((f, _)) = ModelFile::from_bytes(&b) {
                exercise(f);
            }
        }
    }
}

#[test]
fn damaged_rfwr_lwr_lwpls_json_names_what_is_wrong() {
    for (name, f) in small_others() {
        let json = String::from_utf8(f.to_bytes(Encoding::Json).unwrap()).unwrap();
        let mut cases: Vec<(&str, &str, &str)> = vec![
            // RFWR's norm_in may be one value: the memory budget refuses the dimension;
            // the memory learners need one divisor per input.
            (
                "\"n_in\":2",
                "\"n_in\":1000000000",
                if name == "rfwr" { "memory" } else { "norm_in" },
            ),
            ("\"norm_out\":[1.0", "\"norm_out\":[-1.0", "norm_out"),
        ];
        match name {
            "rfwr" => cases.extend([
                ("\"lambda\":", "\"lambda\":-", "lambda"),
                ("\"beta\":[", "\"beta\":[1.0,", "beta"),
                ("\"c\":[", "\"c\":[1e999,", "out of range"),
                ("\"w_gen\":", "\"w_gen\":7", "w_gen"),
            ]),
            _ => cases.extend([
                ("\"rows\":[", "\"rows\":[1.0,", "columns"),
                ("],\"h\":", "],\"h\":-", "h must be"),
                ("\"scale\":[", "\"scale\":[1.0,", "scales"),
                ("\"indexed\":", "\"indexed\":9", "index"),
                ("\"cutoff\":", "\"cutoff\":3", "cutoff"),
            ]),
        }
        for (from, to, expect) in cases {
            assert!(json.contains(from), "{name} fixture lacks {from}");
            let bad = json.replacen(from, to, 1);
            let r = reason(bad.as_bytes());
            assert!(r.contains(expect), "{name}: {from} -> {to}: {r}");
        }
    }
}

#[test]
fn every_algorithm_is_storable() {
    assert_eq!(lwl::io::ALGORITHMS, &["lwpr", "rfwr", "lwr", "lwpls"]);
}
