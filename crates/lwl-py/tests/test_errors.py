"""Bad input raises the right exception, with the Rust message, and leaves the model as it
was."""

import copy

import numpy as np
import pytest

import lwl


@pytest.fixture
def model(cross_train):
    m = lwl.LWPR(2, 1, init_d=50)
    m.update(*cross_train)
    return m


def unchanged(model, call):
    before = copy.deepcopy(model)
    call()
    assert model == before


@pytest.mark.parametrize(
    "x, y, match",
    [
        ([0.1, np.nan], [1.0], r"x\[1\] is not finite"),
        ([0.1, 0.2], [np.inf], r"y\[0\] is not finite"),
        ([[0.1, 0.2], [0.3, -np.inf]], [1.0, 2.0], r"x\[1, 1\] is not finite"),
        ([0.1, 0.2, 0.3], [1.0], "expected 2 inputs, got 3"),
        ([[0.1, 0.2, 0.3]], [1.0], "expected 2 columns"),
        ([[0.1, 0.2], [0.3, 0.4]], [1.0], r"y: expected shape \(2, 1\)"),
        ([0.1, 0.2], [1.0, 2.0], "expected 1 outputs"),
        (np.zeros((2, 2, 2)), [1.0], "1-D or 2-D"),
    ],
)
def test_bad_update_is_value_error_and_changes_nothing(model, x, y, match):
    def call():
        with pytest.raises(ValueError, match=match):
            model.update(x, y)

    unchanged(model, call)


def test_nan_late_in_a_batch_changes_nothing(model, cross_train):
    x, y = cross_train
    x = x[:100].copy()
    x[99, 0] = np.nan

    def call():
        with pytest.raises(ValueError, match=r"x\[99, 0\]"):
            model.update(x, y[:100])

    unchanged(model, call)


@pytest.mark.parametrize(
    "bad",
    [np.array([1 + 2j, 0.5]), np.array(["a", "b"]), np.array(["2020-01-01"], dtype="M8[D]")],
)
def test_wrong_dtype_is_type_error(model, bad):
    def call():
        with pytest.raises(TypeError, match="not supported"):
            model.update(bad, [1.0])
        with pytest.raises(TypeError, match="not supported"):
            model.predict(bad)

    unchanged(model, call)


def test_object_array_that_is_not_numbers_fails(model):
    with pytest.raises((TypeError, ValueError)):
        model.predict(np.array([None, "x"], dtype=object))


def test_bad_predict_input(model):
    with pytest.raises(ValueError, match=r"x\[0\] is not finite"):
        model.predict([np.nan, 0.0])
    with pytest.raises(ValueError, match="expected 2 columns"):
        model.predict(np.zeros((4, 3)))


@pytest.mark.parametrize(
    "params, match",
    [
        (dict(w_gen=-0.1), "w_gen"),
        (dict(init_alpha=-1.0), "init_alpha"),
        (dict(penalty=-1e-6), "penalty"),
        (dict(init_d=-5.0), "init_d"),
        (dict(init_lambda=1.5), "init_lambda"),
        (dict(max_projections=-1), "max_projections"),
        (dict(max_projections=2.5), "max_projections"),
        (dict(norm_in=[1.0, 0.0]), "norm_in"),
        (dict(norm_in=[1.0, 2.0, 3.0]), "norm_in"),
        (dict(kernel="cosine"), "kernel"),
        (dict(meta="maybe"), "meta"),
        (dict(init_alpha=object()), "init_alpha"),
        (dict(no_such_key=1.0), "unknown parameter `no_such_key`; valid keys: init_d"),
    ],
)
def test_bad_parameters_are_value_errors(params, match):
    with pytest.raises(ValueError, match=match):
        lwl.LWPR(2, 1, **params)


def test_one_input_model_asks_for_2d_batches():
    m = lwl.LWPR(1, 1)
    with pytest.raises(ValueError, match=r"shape \(N, 1\) for a batch"):
        m.update(np.linspace(0, 1, 5), np.zeros(5))
    with pytest.raises(ValueError, match=r"shape \(N, 1\) for a batch"):
        m.predict(np.linspace(0, 1, 5))
    assert m.update(np.linspace(0, 1, 5)[:, None], np.zeros(5)).shape == (5,)


@pytest.mark.parametrize("n_in, n_out", [(0, 1), (-2, 1), (2, 0), (2, -1)])
def test_bad_dimensions(n_in, n_out):
    with pytest.raises(ValueError, match="must be at least 1"):
        lwl.LWPR(n_in, n_out)


def test_file_errors(tmp_path, model):
    with pytest.raises(FileNotFoundError, match="missing.lwl"):
        lwl.LWPR.load(tmp_path / "missing.lwl")
    with pytest.raises(OSError):
        model.save(tmp_path / "no_dir" / "m.lwl")
    bad = tmp_path / "bad.lwl"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="bad.lwl: not a model file"):
        lwl.LWPR.load(bad)


def test_corrupt_bytes_are_value_errors(model):
    data = model.to_bytes()
    with pytest.raises(ValueError, match="truncated or padded"):
        lwl.LWPR.from_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or padded"):
        lwl.LWPR.from_bytes(data + b"\0")
    with pytest.raises(ValueError, match="checksum mismatch"):
        lwl.LWPR.from_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(ValueError, match="not lwpr"):
        lwl.LWPR.from_bytes(lwl.RFWR(2, 1).to_bytes())
