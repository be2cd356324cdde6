"""Model files: Python writes and reads the library's own format (``lwl::io``), the same files
the ``lwl`` command line fits, inspects and predicts with, in both encodings.

The CLI prints every float in shortest round-trip form, so its predictions are compared
with Python's bit for bit.
"""

import copy
import csv
import json
import pickle
import subprocess

import numpy as np
import pytest

import lwl

from conftest import LEARNERS, cross_data, make, train
from test_cli_parity import lwl_binary, write_csv

ALGO = {"LWPR": "lwpr", "RFWR": "rfwr", "LWR": "lwr", "LWPLS": "lwpls"}
ENCODINGS = ["lwl", "json"]


def run(*args):
    return subprocess.run([lwl_binary(), *map(str, args)], check=True, capture_output=True,
                          text=True).stdout


def read_csv(text):
    rows = list(csv.reader(text.splitlines()))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def cli_predict(model_path, data_path, *flags):
    return read_csv(run("predict", "--model", model_path, "--data", data_path, *flags))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Training rows, test rows and the test rows as a CSV file with the default names."""
    x, y = cross_data(1200, seed=3)
    xt, yt = cross_data(150, seed=4)
    path = tmp_path_factory.mktemp("data") / "test.csv"
    write_csv(path, xt, yt[:, None])
    # write_csv names the columns x0, x1, y0; the models' default names are x1, x2, y1.
    text = path.read_text().splitlines()
    path.write_text("\n".join(["x1,x2,y1"] + text[1:]) + "\n")
    return x, y, xt, path


def trained(name, x, y):
    return train(make(name), x, y)


@pytest.mark.parametrize("ext", ENCODINGS)
def test_python_model_is_read_by_the_cli(learner_name, data, tmp_path, ext):
    x, y, xt, test_csv = data
    m = trained(learner_name, x[:900], y[:900])
    if LEARNERS[learner_name]["memory"]:
        m.update(x[900:], y[900:])  # samples after the last bandwidth selection, too
    path = tmp_path / f"model.{ext}"
    m.save(path)
    info = json.loads(run("inspect", path, "--json"))
    assert info["algorithm"] == ALGO[learner_name]
    assert info["kind"] == ("Json" if ext == "json" else "Binary")
    assert info["inputs"] == ["x1", "x2"] and info["outputs"] == ["y1"]
    expected = m.n_samples if LEARNERS[learner_name]["memory"] else m.n_updates
    assert info["samples_learned"] == expected
    header, pred = cli_predict(path, test_csv)
    assert header == ["y1"]
    np.testing.assert_array_equal(pred, m.predict(xt))
    if LEARNERS[learner_name]["detailed"]:
        header, full = cli_predict(path, test_csv, "--confidence", "--jacobian")
        assert header == ["y1", "y1_conf", "dy1_dx1", "dy1_dx2"]
        y_hat, conf, jac = m.predict(xt, return_conf=True, return_jacobian=True)
        np.testing.assert_array_equal(full, np.hstack([y_hat, conf, jac.reshape(len(xt), 2)]))
    # The CLI can go on learning the Python model, and Python reads the result.
    train_csv = tmp_path / "more.csv"
    write_csv(train_csv, x[900:1000], y[900:1000, None])
    train_csv.write_text("\n".join(["x1,x2,y1"] + train_csv.read_text().splitlines()[1:]))
    run("update", "--model", path, "--data", train_csv, "--order", "temporal")
    again = type(m).load(path)
    assert again != m
    np.testing.assert_array_equal(again.predict(xt), cli_predict(path, test_csv)[1])


@pytest.mark.parametrize("ext", ENCODINGS)
def test_cli_model_loads_in_python(learner_name, data, tmp_path, ext):
    x, y, xt, test_csv = data
    train_csv = tmp_path / "train.csv"
    write_csv(train_csv, x, np.column_stack([y, x[:, 0] * x[:, 1]]))
    # Own column names: the file carries them into Python.
    lines = train_csv.read_text().splitlines()
    train_csv.write_text("\n".join(["a,b,f,g"] + lines[1:]) + "\n")
    query_csv = tmp_path / "query.csv"
    query_csv.write_text("\n".join(["b,a"] + [f"{r[1]!r},{r[0]!r}" for r in xt.tolist()]))
    params = {"LWPR": ["init_d=50"], "RFWR": ["init_d=50"], "LWR": ["loo_points=200"],
              "LWPLS": ["loo_points=200", "n_projections=2"]}[learner_name]
    sets = [a for p in params for a in ("--set", p)]
    path = tmp_path / f"fit.{ext}"
    run("fit", "--algo", ALGO[learner_name], "--data", train_csv, "--targets", "f,g",
        "--seed", 5, *sets, "--out", path)
    m = getattr(lwl, learner_name).load(path)
    assert type(m) is getattr(lwl, learner_name)
    assert (m.input_names, m.output_names) == (["a", "b"], ["f", "g"])
    header, pred = cli_predict(path, query_csv)
    assert header == ["f", "g"]
    np.testing.assert_array_equal(m.predict(xt), pred)
    generic = lwl.load(path)
    assert type(generic) is type(m) and generic == m
    # A model that came from the CLI saves back to the same bytes.
    if ext == "lwl":
        assert m.to_bytes() == path.read_bytes()
    else:
        m.save(tmp_path / "again.json")
        assert (tmp_path / "again.json").read_bytes() == path.read_bytes()


def test_binary_and_json_hold_the_same_model(learner_name, data, tmp_path):
    x, y, xt, _ = data
    m = trained(learner_name, x, y)
    m.save(tmp_path / "m.lwl")
    m.save(tmp_path / "m.json")
    assert (tmp_path / "m.lwl").read_bytes() == m.to_bytes()
    assert (tmp_path / "m.lwl").read_bytes().startswith(b"LWLMODEL")
    doc = json.loads((tmp_path / "m.json").read_text())
    assert (doc["magic"], doc["format_version"], doc["algorithm"]) == (
        "lwl-model", 4, ALGO[learner_name])
    a, b = lwl.load(tmp_path / "m.lwl"), lwl.load(tmp_path / "m.json")
    assert a == b == m
    np.testing.assert_array_equal(a.predict(xt), b.predict(xt))
    # from_bytes reads a JSON file's content too.
    assert type(m).from_bytes((tmp_path / "m.json").read_bytes()) == m


@pytest.mark.parametrize("how", ["pickle", "deepcopy", "copy"])
def test_pickle_and_copies_are_model_file_bytes(learner_name, data, how):
    x, y, xt, _ = data
    m = trained(learner_name, x[:800], y[:800])
    m.input_names, m.output_names = ["q1", "q2"], ["tau"]
    blob = pickle.dumps(m)
    assert m.to_bytes() in blob  # the pickle holds the model-file bytes
    c = {"pickle": lambda: pickle.loads(blob), "deepcopy": lambda: copy.deepcopy(m),
         "copy": lambda: copy.copy(m)}[how]()
    assert c == m and c is not m
    assert (c.input_names, c.output_names) == (["q1", "q2"], ["tau"])
    np.testing.assert_array_equal(c.predict(xt), m.predict(xt))
    pc, pm = c.update(x[800:], y[800:]), m.update(x[800:], y[800:])
    if pc is not None:
        np.testing.assert_array_equal(pc, pm)
    if hasattr(m, "finish_training"):
        c.finish_training()
        m.finish_training()
    assert c == m
    np.testing.assert_array_equal(c.predict(xt), m.predict(xt))


@pytest.mark.parametrize("ext", ENCODINGS)
def test_damaged_files_raise_value_error_with_the_reason(learner_name, data, tmp_path, ext):
    x, y, _, _ = data
    m = trained(learner_name, x[:300], y[:300])
    good = tmp_path / f"m.{ext}"
    m.save(good)
    raw = good.read_bytes()
    bad = tmp_path / f"bad.{ext}"
    cuts = sorted({0, 1, 7, 8, 23, 24, 25, len(raw) // 3, len(raw) // 2, len(raw) - 1})
    for cut in cuts:
        bad.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match=r"^malformed model file: .*bad\." + ext + ": "):
            type(m).load(bad)
        with pytest.raises(ValueError, match="^malformed model file: "):
            type(m).from_bytes(raw[:cut])
    if ext == "lwl":
        bad.write_bytes(raw[:30])
        with pytest.raises(ValueError, match="truncated or padded file"):
            type(m).load(bad)
        bad.write_bytes(raw + b"\0")
        with pytest.raises(ValueError, match="truncated or padded file"):
            type(m).load(bad)
    # Flipped bytes: the checksum refuses every damaged binary file; a damaged JSON file is
    # refused or, when the damage is a valid edit, loads as a working model.
    rng = np.random.default_rng(0)
    for pos in rng.integers(0, len(raw), size=60):
        damaged = bytearray(raw)
        damaged[pos] ^= 1 << int(rng.integers(0, 8))
        bad.write_bytes(bytes(damaged))
        try:
            loaded = type(m).load(bad)
        except ValueError as e:
            assert str(e).startswith("malformed model file: ")
            continue
        assert ext == "json", f"a damaged binary file loaded (byte {pos})"
        loaded.predict(np.zeros(2))


def test_wrong_learner_and_bad_names_are_value_errors(tmp_path):
    m = lwl.RFWR(2, 1)
    path = tmp_path / "rfwr.lwl"
    m.save(path)
    with pytest.raises(ValueError, match=r"rfwr.lwl: this is an rfwr model, not lwpr"):
        lwl.LWPR.load(path)
    with pytest.raises(ValueError, match="this is an rfwr model, not lwr"):
        lwl.LWR.from_bytes(m.to_bytes())
    assert isinstance(lwl.load(path), lwl.RFWR)
    with pytest.raises(ValueError, match="must end in .lwl"):
        m.save(tmp_path / "model.pkl")
    assert not (tmp_path / "model.pkl").exists()
    with pytest.raises(FileNotFoundError):
        lwl.load(tmp_path / "missing.lwl")
    (tmp_path / "junk.lwl").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="junk.lwl: not a model file"):
        lwl.load(tmp_path / "junk.lwl")
    for bad, reason in [(["a"], "1 input names for 2 inputs"),
                        (["a", "a"], 'input name "a" appears twice'),
                        (["a", ""], "input name 1 is empty")]:
        with pytest.raises(ValueError, match=reason):
            m.input_names = bad
    with pytest.raises(ValueError, match="2 output names for 1 outputs"):
        m.output_names = ["u", "v"]
    assert (m.input_names, m.output_names) == (["x1", "x2"], ["y1"])


def test_a_failed_save_leaves_everything_as_it_was(tmp_path):
    # The target is a directory: the rename of the written temporary file fails.
    target = tmp_path / "taken.lwl"
    target.mkdir()
    (target / "inside").write_bytes(b"kept")
    with pytest.raises(OSError, match="taken.lwl"):
        lwl.LWPR(2, 1).save(target)
    assert (target / "inside").read_bytes() == b"kept"
    with pytest.raises(OSError):
        lwl.LWPR(2, 1).save(tmp_path / "no_dir" / "m.lwl")
    assert [p.name for p in tmp_path.iterdir()] == ["taken.lwl"]  # no temporary left


def test_sklearn_feature_names_reach_the_cli(tmp_path):
    pd = pytest.importorskip("pandas")
    from lwl.sklearn import LWPRRegressor

    x, y = cross_data(800, seed=9)
    frame = pd.DataFrame({"elbow": x[:, 0], "wrist": x[:, 1]})
    est = LWPRRegressor(init_d=20.0).fit(frame, y)
    assert est.model_.input_names == ["elbow", "wrist"]
    path = tmp_path / "est.lwl"
    est.model_.save(path)
    query = tmp_path / "q.csv"
    query.write_text("wrist,elbow\n" + "\n".join(f"{b!r},{a!r}" for a, b in x[:20].tolist()))
    _, pred = cli_predict(path, query)
    np.testing.assert_array_equal(pred[:, 0], est.predict(frame.iloc[:20]))
