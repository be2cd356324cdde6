"""Importing the LWPR C library's files from Python (files built from the fuzz seeds, which
are valid C-library files once their magic is put back)."""

from pathlib import Path

import numpy as np
import pytest

import lwl

SEEDS = Path(__file__).resolve().parents[3] / "fuzz" / "corpus" / "load_lwpr_c"


@pytest.mark.parametrize("seed, magic", [("seed-binary", b"LWPR"), ("seed-xml", b"<LWPR ")])
def test_import_predicts_and_keeps_learning(tmp_path, seed, magic):
    path = tmp_path / "model.bin"
    path.write_bytes(magic + (SEEDS / seed).read_bytes()[1:])
    model = lwl.import_lwpr_c(path)
    assert isinstance(model, lwl.LWPR)
    x = np.full(model.n_in, 0.1)
    y0 = model.predict(x)
    assert np.all(np.isfinite(y0))
    model.update(x, np.full(model.n_out, 0.2))
    assert model.n_updates > 0


def test_import_rejects_other_files(tmp_path):
    own = tmp_path / "own.lwl"
    lwl.LWPR(2, 1).save(own)
    with pytest.raises(ValueError):
        lwl.import_lwpr_c(own)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError):
        lwl.import_lwpr_c(junk)
    with pytest.raises(OSError):
        lwl.import_lwpr_c(tmp_path / "missing.bin")
