"""The content-addressed result cache (rom._result_cache): a stored result is returned only for the same
inputs and code, unreadable entries are recomputed, and ROM_NO_CACHE / cache=False switch it off."""

import json

import numpy as np
import pytest

from identification import CalibrationResult
from rom import _result_cache as rc


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ROM_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("ROM_NO_CACHE", raising=False)
    return tmp_path / "results"


def _counting(value):
    calls = []

    def compute():
        calls.append(1)
        return value

    return compute, calls


def _plain(kind, inputs, compute, cache=True):
    return rc.load_or_compute(kind, inputs, compute, encode=lambda v: {"v": v}, decode=lambda d: d["v"],
                              cache=cache)


def test_second_call_reads_the_stored_result_and_other_inputs_compute_again(cache_dir):
    compute, calls = _counting([1.5, 2.0])
    first, key1 = _plain("demo", {"n": 3, "x": 0.1}, compute)
    second, key2 = _plain("demo", {"x": 0.1, "n": 3}, compute)  # same inputs, other order
    assert (first, key1) == ([1.5, 2.0], None)
    assert second == [1.5, 2.0] and key2 is not None and len(calls) == 1
    _, key3 = _plain("demo", {"n": 3, "x": float(np.nextafter(0.1, 1.0))}, compute)  # one ulp away
    assert key3 is None and len(calls) == 2
    _, key4 = _plain("other-kind", {"n": 3, "x": 0.1}, compute)
    assert key4 is None and len(calls) == 3
    assert len(list((cache_dir / "demo").glob("*.json"))) == 2


def test_key_depends_on_the_code_fingerprint(cache_dir, monkeypatch):
    key = rc.cache_key("demo", {"n": 1})
    monkeypatch.setattr(rc, "code_fingerprint", lambda: "another version of the code")
    assert rc.cache_key("demo", {"n": 1}) != key


def test_unreadable_or_foreign_entries_are_recomputed_and_replaced(cache_dir):
    compute, calls = _counting(7)
    _plain("demo", {"n": 1}, compute)
    (path,) = (cache_dir / "demo").glob("*.json")
    path.write_text("{ not json")
    value, key = _plain("demo", {"n": 1}, compute)
    assert (value, key, len(calls)) == (7, None, 2)
    entry = json.loads(path.read_text())
    entry["inputs"] = {"n": 2}  # a file whose stored inputs are not the asked ones is not used
    path.write_text(json.dumps(entry))
    assert _plain("demo", {"n": 1}, compute)[1] is None and len(calls) == 3


def test_no_cache_computes_every_time_and_stores_nothing(cache_dir, monkeypatch):
    compute, calls = _counting(1)
    _plain("demo", {"n": 1}, compute, cache=False)
    monkeypatch.setenv("ROM_NO_CACHE", "1")
    _plain("demo", {"n": 1}, compute)
    _plain("demo", {"n": 1}, compute)
    assert len(calls) == 3 and not cache_dir.exists()


def test_calibration_result_round_trips_bit_for_bit(cache_dir):
    rng = np.random.default_rng(0)
    res = CalibrationResult(params={"EI": float(rng.random()) * 1e5, "GJ": 1 / 3}, theta=rng.normal(size=3),
                            success=True, steps=6, cost_initial=20.3 + 1 / 7, cost=18.7, frequencies_hz=rng.random(4),
                            static_mm=rng.random(10), frequency_error_pct=rng.normal(size=4) * 1e-3,
                            static_rms_mm=0.58, static_converged=True, message="converged", solver="lm")
    compute, calls = _counting(res)
    kw = dict(encode=CalibrationResult.to_json, decode=CalibrationResult.from_json)
    rc.load_or_compute("article-calibration", {"a": 1}, compute, **kw)
    back, key = rc.load_or_compute("article-calibration", {"a": 1}, compute, **kw)
    assert key is not None and len(calls) == 1
    for name in ("theta", "frequencies_hz", "static_mm", "frequency_error_pct"):
        assert np.array_equal(getattr(back, name), getattr(res, name))
    assert back.params == res.params and back.cost_initial == res.cost_initial and back.steps == res.steps
