//! lwl's own model files (JSON and binary): loading arbitrary bytes must return a model that
//! passed validation or an error, never panic, and a loaded model must survive a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lwl::io::{Encoding, ModelFile};

fuzz_target!(|data: &[u8]| {
    if let Ok((file, _)) = ModelFile::from_bytes(data) {
        for enc in [Encoding::Json, Encoding::Binary] {
            let bytes = file.to_bytes(enc).expect("a loaded model encodes");
            let (back, _) = ModelFile::from_bytes(&bytes).expect("an encoded model loads");
            assert_eq!(back, file);
        }
        let l = file.model.learner();
        let x = vec![0.1; l.n_in()];
        let mut y = vec![0.0; l.n_out()];
        match l.predict(&x, &mut y) {
            // A memory-based learner may hold no samples yet.
            Ok(()) | Err(lwl::Error::Empty(_)) => {}
            Err(e) => panic!("a loaded model predicts: {e}"),
        }
    }
});
