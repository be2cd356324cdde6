//! The LWPR C library's binary and XML files: arbitrary bytes give an imported model that
//! passed validation and can learn, or an error; never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lwl::io::ModelFile;

fuzz_target!(|data: &[u8]| {
    // Steer half the inputs to each importer by their magic.
    let mut bytes = Vec::with_capacity(data.len() + 8);
    match data.first() {
        Some(b) if b & 1 == 0 => bytes.extend_from_slice(b"LWPR"),
        Some(_) => bytes.extend_from_slice(b"<LWPR "),
        None => {}
    }
    bytes.extend_from_slice(data.get(1..).unwrap_or(&[]));
    if let Ok((mut file, _)) = ModelFile::from_bytes(&bytes) {
        let l = file.model.learner_mut();
        let x = vec![0.1; l.n_in()];
        let y = vec![0.2; l.n_out()];
        l.learn(&x, &y).expect("an imported model learns");
    }
});
