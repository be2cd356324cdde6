//! Hostile files must not make the loaders allocate more than their size justifies: every
//! length prefix and count of small valid files is overwritten with huge values, and the
//! peak heap use while loading is measured by a counting allocator.
#![allow(unsafe_code)] // the counting allocator below

use lwl::LwprParams;
use lwl::io::{Encoding, Meta, Model, ModelFile};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

// Per-thread counters: the test harness runs tests on several threads at once, and a
// process-wide count would mix their allocations into each other's peaks.
thread_local! {
    static CURRENT: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn add(bytes: isize) {
    // `try_with`: the allocator also runs while thread-locals are being torn down.
    let _ = CURRENT.try_with(|c| {
        let now = c.get() + bytes;
        c.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
}

// SAFETY: forwards to the system allocator unchanged and only counts sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        add(layout.size() as isize);
        // SAFETY: same layout as given.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        add(-(layout.size() as isize));
        // SAFETY: ptr came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        add(new_size as isize - layout.size() as isize);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Peak extra heap while loading `bytes`, on this thread.
fn peak_while_loading(bytes: &[u8]) -> usize {
    let base = CURRENT.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let _ = ModelFile::from_bytes(bytes);
    (PEAK.with(Cell::get) - base).max(0) as usize
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

fn reseal(payload: &[u8]) -> Vec<u8> {
    let mut out = b"LWLMODEL".to_vec();
    out.extend_from_slice(&lwl::io::FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The limit the loaders promise for a file this small (see `docs/io.md`): far below it.
const LIMIT: usize = 8 << 20;

fn small_model() -> ModelFile {
    let mut m = LwprParams::new(2, 1).init_d(10.0).w_gen(0.2).build().unwrap();
    let mut yp = [0.0];
    for i in 0..80 {
        let x = [(i % 9) as f64 / 4.0 - 1.0, (i / 9) as f64 / 4.0 - 1.0];
        m.update(&x, &[x[0] * x[1]], &mut yp).unwrap();
    }
    ModelFile { meta: Meta::default_names(2, 1), model: Model::Lwpr(m) }
}

#[test]
fn huge_length_prefixes_in_binary_files_allocate_little() {
    let good = small_model().to_bytes(Encoding::Binary).unwrap();
    let payload = &good[24..];
    assert!(peak_while_loading(&good) < LIMIT);
    let mut worst = 0;
    // A maximal 10-byte varint (and a 2^62 one) at every position.
    for huge in [
        &[0xffu8, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01][..],
        &[0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x40],
    ] {
        for i in 0..payload.len().saturating_sub(huge.len()) {
            let mut p = payload.to_vec();
            p[i..i + huge.len()].copy_from_slice(huge);
            worst = worst.max(peak_while_loading(&reseal(&p)));
        }
    }
    assert!(worst < LIMIT, "a {}-byte file made the loader allocate {worst} bytes", good.len());
}

#[test]
fn huge_counts_in_json_files_allocate_little() {
    let good = String::from_utf8(small_model().to_bytes(Encoding::Json).unwrap()).unwrap();
    for (from, to) in [
        ("\"n_in\":2", "\"n_in\":4000000000"),
        ("\"n_in\":2", "\"n_in\":1400"),
        ("\"n_out\":1", "\"n_out\":4000000000"),
        ("\"max_projections\":2", "\"max_projections\":4000000000"),
        ("\"Spherical\":10.0", "\"Full\":[1.0]"),
    ] {
        assert!(good.contains(from), "{from}");
        let bad = good.replacen(from, to, 1);
        let peak = peak_while_loading(bad.as_bytes());
        assert!(peak < LIMIT, "{to}: {peak} bytes");
        assert!(ModelFile::from_bytes(bad.as_bytes()).is_err(), "{to} accepted");
    }
}

#[test]
fn huge_counts_in_c_library_files_allocate_little() {
    // A minimal binary header with nIn, nOut and the name length set to i32::MAX in turn.
    for field in 0..3 {
        let mut b = b"LWPR".to_vec();
        b.extend_from_slice(&(-1i32).to_ne_bytes());
        for k in 0..3 {
            let v = if k == field { i32::MAX } else { 2 };
            b.extend_from_slice(&v.to_ne_bytes());
        }
        b.extend_from_slice(&[0u8; 64]);
        assert!(peak_while_loading(&b) < LIMIT);
        assert!(ModelFile::from_bytes(&b).is_err());
    }
    for xml in [
        "<LWPR nIn='100000' nOut='1'></LWPR>",
        "<LWPR nIn='2' nOut='100000000'></LWPR>",
        "<LWPR nIn='2' nOut='1'><vector name='norm_in' length='1000000000000'> 1 2 </vector></LWPR>",
        "<LWPR nIn='2' nOut='1'><matrix name='init_D' rows='4294967296' columns='4294967296'> 1 </matrix></LWPR>",
    ] {
        let peak = peak_while_loading(xml.as_bytes());
        assert!(peak < LIMIT, "{xml}: {peak} bytes");
        assert!(ModelFile::from_bytes(xml.as_bytes()).is_err(), "{xml} accepted");
    }
    // numRFS is only a hint (the C library preallocates with it); the fields are counted.
    let xml = "<LWPR nIn='2' nOut='1'><SubModel out_dim='0' numRFS='2000000000'></SubModel></LWPR>";
    assert!(peak_while_loading(xml.as_bytes()) < LIMIT);
    let (f, _) = ModelFile::from_bytes(xml.as_bytes()).unwrap();
    assert_eq!(f.model.learner().n_fields(), vec![0]);
}
