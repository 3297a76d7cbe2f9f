"""Scan codec (issue 2, "Scan codec"): round trips, input checks, and strict decoding.

Round trip: the no-return mask and the off-grid returns are exact, ranges within step/2
(plus float32 rounding of the decoded value). Decoding arbitrary or mutated bytes only ever
raises WireError.
"""

from __future__ import annotations

import json
import struct
import zlib
from types import SimpleNamespace

import numpy as np
import pytest
import zstandard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proto import scan_codec as sc
from proto.errors import WireError
from proto.scan_codec import decode_scan, encode_scan

FUZZ = settings(max_examples=1500, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _scan(seed: int, channels: int, columns: int, nan_fraction: float) -> np.ndarray:
    """A range image with smooth rows, edges, 2 cm noise and random no-returns."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(1.0, 80.0, size=(channels, 1))
    slope = rng.normal(0.0, 0.05, size=(channels, 1))
    r = base + slope * np.arange(columns) + rng.normal(0.0, 0.02, (channels, columns))
    jumps = rng.random((channels, columns)) < 0.05
    r += np.cumsum(jumps * rng.normal(0.0, 5.0, (channels, columns)), axis=1)
    r = np.clip(r, 0.0, 150.0)
    r[rng.random((channels, columns)) < nan_fraction] = np.nan
    return r.astype(np.float32)


def _check_round_trip(ranges, extras=None, step=0.01):
    dec = decode_scan(encode_scan(ranges, extras, step_m=step))
    assert dec.ranges_m.dtype == np.float32 and dec.ranges_m.shape == ranges.shape
    assert np.array_equal(np.isnan(dec.ranges_m), np.isnan(ranges))
    ok = ~np.isnan(ranges)
    err = np.abs(dec.ranges_m[ok].astype(np.float64) - ranges[ok].astype(np.float64))
    # float32 rounding of the decoded value adds at most half an ulp of the range
    bound = step / 2 + np.spacing(np.abs(ranges[ok]).astype(np.float32)) / 2 + 1e-12
    assert np.all(err <= bound)
    want = np.zeros((0, 3), np.float32) if extras is None else np.asarray(extras, np.float32)
    assert dec.extra_points_m.dtype == np.float32 and dec.extra_points_m.shape == want.shape
    assert np.array_equal(dec.extra_points_m.view(np.uint32), want.view(np.uint32))
    assert dec.step_m == step
    return dec


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), channels=st.integers(1, 9),
       columns=st.integers(1, 90), nan_fraction=st.sampled_from([0.0, 0.1, 0.6, 1.0]),
       step=st.sampled_from([0.01, 0.001, 0.05, 0.3]), n_extra=st.integers(0, 5))
def test_round_trip_random_scans(seed, channels, columns, nan_fraction, step, n_extra):
    ranges = _scan(seed, channels, columns, nan_fraction)
    extras = np.random.default_rng(seed).normal(0, 30, (n_extra, 3)).astype(np.float32)
    _check_round_trip(ranges, extras if n_extra else None, step)


@settings(max_examples=200, deadline=None)
@given(values=st.lists(st.one_of(st.floats(0.0, 40000.0, width=32), st.just(float("nan"))),
                       min_size=1, max_size=120), columns=st.integers(1, 12))
def test_round_trip_arbitrary_values(values, columns):
    columns = min(columns, len(values))
    ranges = np.asarray(values[:len(values) // columns * columns], np.float32)
    _check_round_trip(ranges.reshape(-1, columns))


@settings(max_examples=100, deadline=None)
@given(points=st.lists(st.tuples(*[st.floats(width=32, allow_nan=False,
                                             allow_infinity=False)] * 3), max_size=40))
def test_extra_points_bit_exact(points):
    extras = np.asarray(points, np.float32).reshape(-1, 3)
    _check_round_trip(_scan(1, 4, 33, 0.1), extras)


def test_special_shapes():
    _check_round_trip(np.full((3, 17), np.nan, np.float32))      # all no-return
    _check_round_trip(_scan(2, 16, 1, 0.0))                       # one column
    _check_round_trip(_scan(3, 1, 1000, 0.0))                     # one channel, no NaN
    _check_round_trip(np.zeros((2, 5), np.float32))               # zero range is valid
    _check_round_trip(_scan(4, 5, 40, 0.3).astype(np.float64))    # float64 input
    extras = np.array([[1e-30, -0.0, 3.4e38]], np.float32)
    _check_round_trip(_scan(5, 2, 9, 0.0), extras)


def test_street_scan_and_cropped_windows():
    from services.bench.street_scene import street_scan
    ranges, el, az = street_scan(np.random.default_rng(7))
    assert ranges.shape == (64, 1024) and el.shape == (64,) and az.shape == (1024,)
    data = encode_scan(ranges)
    assert len(data) * 8 / ranges.size < 4.0   # issue 2: under 4 bits per point
    _check_round_trip(ranges)
    for a, b in [(0, 1), (100, 228), (1000, 1024), (3, 517)]:
        window = np.ascontiguousarray(ranges[:, a:b])
        dec = _check_round_trip(window)
        full = decode_scan(data).ranges_m[:, a:b]
        assert np.nanmax(np.abs(dec.ranges_m - full)) <= 0.0100001


@pytest.mark.parametrize("ranges, extras, step", [
    (np.array([[1.0, np.inf]]), None, 0.01),
    (np.array([[1.0, -0.1]]), None, 0.01),
    (np.array([[1.0, 5e4]]), None, 0.01),          # 5e6 steps >= 2**22
    (np.ones(5), None, 0.01),
    (np.ones((2, 2, 2)), None, 0.01),
    (np.ones((0, 4)), None, 0.01),
    (np.ones((2, 3), np.int32), None, 0.01),
    (np.ones((2, 3)), None, 0.0),
    (np.ones((2, 3)), None, float("nan")),
    (np.ones((2, 3)), None, True),
    (np.ones((2, 3)), np.ones((4, 2)), 0.01),
    (np.ones((2, 3)), np.array([[0.0, np.nan, 1.0]]), 0.01),
    (np.ones((2, 3)), np.array([[0, 1, 2]]), 0.01),
])
def test_encode_rejects_bad_input(ranges, extras, step):
    with pytest.raises(ValueError):
        encode_scan(ranges, extras, step_m=step)


_VALID = [encode_scan(_scan(s, c, w, f), np.ones((n, 3), np.float32) * s)
          for s, c, w, f, n in [(1, 6, 70, 0.1, 2), (2, 3, 17, 0.0, 0), (3, 8, 40, 0.5, 1)]]


def _recrc(body: bytes) -> bytes:
    return body[:-4] + struct.pack("<I", zlib.crc32(body[:-4]))


def _decode_only_wire_error(data: bytes) -> None:
    try:
        dec = decode_scan(data)
    except WireError:
        return
    assert dec.ranges_m.dtype == np.float32 and dec.extra_points_m.shape[1] == 3


@FUZZ
@given(st.binary(max_size=300))
def test_arbitrary_bytes(data):
    _decode_only_wire_error(data)
    _decode_only_wire_error(sc.MAGIC + bytes([sc.VERSION]) + data)


@FUZZ
@given(which=st.integers(0, len(_VALID) - 1), flips=st.lists(st.integers(0, 2**20), min_size=1,
                                                             max_size=4), recrc=st.booleans())
def test_bit_flips(which, flips, recrc):
    data = bytearray(_VALID[which])
    for f in flips:
        data[(f // 8) % len(data)] ^= 1 << (f % 8)
    _decode_only_wire_error(_recrc(bytes(data)) if recrc else bytes(data))


@FUZZ
@given(which=st.integers(0, len(_VALID) - 1), cut=st.integers(0, 2**16), recrc=st.booleans())
def test_truncations(which, cut, recrc):
    data = _VALID[which][:cut % len(_VALID[which])]
    _decode_only_wire_error(_recrc(data) if recrc and len(data) > 4 else data)


@FUZZ
@given(a=st.integers(0, len(_VALID) - 1), b=st.integers(0, len(_VALID) - 1),
       i=st.integers(0, 2**16), j=st.integers(0, 2**16), junk=st.binary(max_size=20),
       recrc=st.booleans())
def test_splices(a, b, i, j, junk, recrc):
    x, y = _VALID[a], _VALID[b]
    data = x[:i % len(x)] + junk + y[j % len(y):]
    _decode_only_wire_error(_recrc(data) if recrc and len(data) > 4 else data)


def _replace_section(data: bytes, index: int, frame: bytes, raw_len: int) -> bytes:
    """A copy of ``data`` whose section ``index`` is ``frame`` claiming ``raw_len`` bytes."""
    hdr, lens = sc._HEADER.size, sc._LENGTHS.size
    lengths = list(sc._LENGTHS.unpack_from(data, hdr))
    pos = hdr + lens + sum(lengths[0:2 * index:2])
    tail = data[pos + lengths[2 * index]:]
    lengths[2 * index], lengths[2 * index + 1] = len(frame), raw_len
    return _recrc(data[:hdr] + sc._LENGTHS.pack(*lengths) + data[hdr + lens:pos] + frame + tail)


def test_decompression_bomb_is_refused():
    data = encode_scan(_scan(9, 4, 64, 0.0))
    bomb = zstandard.ZstdCompressor().compress(b"\0" * (64 << 20))
    for raw in [32, 64 << 20]:                          # header honest or lying about size
        with pytest.raises(WireError) as exc:
            decode_scan(_replace_section(data, 0, bomb, raw))
        assert exc.value.cause == "size"
    no_size = zstandard.ZstdCompressor(write_content_size=False).compress(b"\xff" * 32)
    with pytest.raises(WireError):
        decode_scan(_replace_section(data, 0, no_size, 32))


def test_limits_and_header_checks():
    data = encode_scan(_scan(3, 8, 100, 0.1), np.ones((3, 3), np.float32))
    for kwargs in [dict(max_channels=7), dict(max_columns=99), dict(max_extra_points=2),
                   dict(max_bytes=len(data) - 1)]:
        with pytest.raises(WireError) as exc:
            decode_scan(data, **kwargs)
        assert exc.value.cause == "size"
    with pytest.raises(WireError) as exc:
        decode_scan(_recrc(data[:4] + bytes([sc.VERSION + 1]) + data[5:]))
    assert exc.value.cause == "schema"
    with pytest.raises(WireError):
        decode_scan(b"XXXX" + data[4:])
    with pytest.raises(WireError) as exc:
        decode_scan("not bytes")  # type: ignore[arg-type]
    assert exc.value.cause == "type"
    assert decode_scan(bytearray(data)).ranges_m.shape == (8, 100)


def test_bench_reads_npz(tmp_path, capsys):
    from services.bench import codec as bench
    ranges = _scan(11, 8, 256, 0.05)
    path = tmp_path / "scan.npz"
    np.savez(path, ranges=ranges, elevation_deg=np.linspace(2, -24.8, 8),
             azimuth_deg=np.linspace(-180, 180, 256, endpoint=False))
    args = SimpleNamespace(scan=str(path), json=True, repeats=1, scans=1, seed=0)
    assert bench.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scan"]["shape"] == [8, 256]
    for name, row in out["methods"].items():
        assert set(row) >= {"bytes", "encode_ms", "decode_ms", "max_error_m"}, name
    assert out["methods"]["ours"]["max_error_m"] <= 0.005 + 1e-5
    assert out["methods"]["zstd"]["max_error_m"] == 0.0


def test_work_buffers_do_not_leak_between_calls():
    """The codec reuses per-thread work buffers: results must not depend on earlier calls of
    other shapes, and returned arrays must not alias the buffers."""
    a, b = _scan(21, 64, 1024, 0.07), _scan(22, 5, 77, 0.3)
    data_a, data_b = encode_scan(a), encode_scan(b)
    dec_a = decode_scan(data_a)
    kept = dec_a.ranges_m.copy()
    assert encode_scan(b) == data_b and encode_scan(a) == data_a
    decode_scan(data_b)
    decode_scan(data_a)
    assert np.array_equal(dec_a.ranges_m, kept, equal_nan=True)  # not overwritten
    big = _scan(23, 200, 1000, 0.1)                                # above the reuse limit
    assert decode_scan(encode_scan(big)).ranges_m.shape == big.shape
    assert encode_scan(a) == data_a


def test_threads_get_their_own_work_buffers():
    from concurrent.futures import ThreadPoolExecutor
    scans = [_scan(30 + i, 16 + 8 * i, 300 + 50 * i, 0.1) for i in range(4)]
    serial = [encode_scan(s) for s in scans]

    def work(i):
        return [(encode_scan(scans[i]), decode_scan(serial[i]).ranges_m) for _ in range(20)]

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(work, range(4)))
    for i, runs in enumerate(results):
        ref = decode_scan(serial[i]).ranges_m
        for data, ranges in runs:
            assert data == serial[i] and np.array_equal(ranges, ref, equal_nan=True)


def test_predict_level_matches_the_direct_formulas():
    """The fast padded-layout predictor equals a plain per-cell transcription of the model."""
    from proto import scan_codec_transform as tr
    rng = np.random.default_rng(5)
    for _ in range(30):
        c, w = int(rng.integers(1, 6)), int(rng.integers(2, 120))
        v = rng.integers(0, 3000, (c, w)).astype(np.int32)
        v[:, ::3] += rng.integers(-40, 40, (c, (w + 2) // 3)).astype(np.int32)
        m = rng.random((c, w)) > 0.2
        for s in tr.level_strides(w, 4):
            cols, pred, ctx = tr.predict_level(v, m, s)
            known, km = v[:, ::2 * s], m[:, ::2 * s]
            k = known.shape[1]
            for ch in range(c):
                def kv(i):
                    return int(known[ch, min(max(i, 0), k - 1)])

                def kmask(i):
                    return bool(km[ch, min(max(i, 0), k - 1)])

                for j, p in enumerate(range(s, w, 2 * s)):
                    left, right = kv(j), kv(j + 1)
                    ml, mr = kmask(j), kmask(j + 1)
                    want = (left + right) >> 1
                    if ml != mr:
                        want = left if ml else right
                    sd = [abs(kv(i - 1) - 2 * kv(i) + kv(i + 1)) for i in range(j - 2, j + 4)]
                    act = sd[2] + sd[3]
                    ctx_want = (act >= 24) + (act >= 64) if ml and mr else tr.EDGE
                    taps_ok = all(kmask(i) for i in (j - 3, j - 2, j, j + 1, j + 3, j + 4))
                    if (s <= 4 and ml and mr and max(sd) < 16 and taps_ok
                            and p - 7 * s >= 0 and p + 7 * s < w):
                        total = (36 * (left + right) + 28 * (kv(j - 1) + kv(j + 2))
                                 + 12 * (kv(j - 2) + kv(j + 3)) - 12 * (kv(j - 3) + kv(j + 4)))
                        want = (total + 64) >> 7
                    assert pred[ch, j] == want, (c, w, s, ch, j)
                    assert ctx[ch, j] == (ctx_want if m[ch, p] else tr.N_CONTEXTS)
