"""``v2v bench codec``: our scan codec against Draco and plain zstd (issue 2, "Benchmark").

Each method compresses the same organised scans; the runs are interleaved (every repeat
runs every method on every scan in turn) so that load from other processes hits all
methods alike. Reported per method: ``bytes`` (median over scans), ``encode_ms`` and
``decode_ms`` (medians over all runs), ``max_error_m`` (worst over scans of the largest
Euclidean distance between an original 3-D point, from range, elevation and azimuth, and
its decoded counterpart). ``encode_cpu_ms``/``decode_cpu_ms`` are the same medians in
thread CPU time, which other processes on a shared machine disturb less than wall time.

- ``ours``: :func:`proto.scan_codec.encode_scan` / ``decode_scan`` (1 cm step).
- ``draco14`` / ``draco16``: DracoPy point cloud of the valid x,y,z (float32),
  ``quantization_bits`` 14 / 16, ``compression_level`` 7. Draco reorders points, so the
  error is measured on a second encode with ``preserve_order=True`` (same quantisation
  grid); that its decoded points equal the reordered (and de-duplicated) ones as a set
  is checked.
- ``zstd``: raw float32 x,y,z of the whole grid (NaN for no return), zstd level 3.

DracoPy is a bench-only extra (``pip install .[bench]``); without it those rows are skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import zstandard

from proto.scan_codec import decode_scan, encode_scan

HELP = "scan codec vs Draco (14/16 bit) and zstd: bytes, ms, max 3-D error (--json)"

#: targets of issue 2 on a 64x1024 frame
TARGET_BYTES = 30_000
TARGET_ERROR_M = 0.005
TARGET_CODEC_MS = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scan", metavar="FILE.npz", help="organised scan: ranges "
                        "(C,W float32 m, NaN = no return), elevation_deg (C), azimuth_deg (W)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=11, help="interleaved runs per scan")
    parser.add_argument("--scans", type=int, default=3, help="synthetic scans without --scan")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic scans")


def load_scan(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ranges_m float32 (C,W), elevation_rad (C,), azimuth_rad (W,))`` from an .npz."""
    with np.load(path) as f:
        ranges = np.asarray(f["ranges"], np.float32)
        elevation = np.deg2rad(np.asarray(f["elevation_deg"], np.float64))
        azimuth = np.deg2rad(np.asarray(f["azimuth_deg"], np.float64))
    if ranges.ndim != 2 or elevation.shape != ranges.shape[:1] or \
            azimuth.shape != ranges.shape[1:]:
        raise ValueError(f"{path}: ranges {ranges.shape} does not match elevation "
                         f"{elevation.shape} and azimuth {azimuth.shape}")
    return ranges, elevation, azimuth


def to_xyz(ranges: np.ndarray, elevation: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Sensor-frame points (C, W, 3) float64 of a range image (NaN stays NaN)."""
    ce = np.cos(elevation)[:, None]
    unit = np.stack([ce * np.cos(azimuth)[None, :], ce * np.sin(azimuth)[None, :],
                     np.broadcast_to(np.sin(elevation)[:, None], ranges.shape)], axis=-1)
    return ranges.astype(np.float64)[..., None] * unit


class _Ours:
    def __init__(self, scan):
        self.ranges, self.el, self.az = scan

    def encode(self):
        return encode_scan(self.ranges)

    def decode(self, data):
        return decode_scan(data).ranges_m

    def max_error(self, decoded):
        if not np.array_equal(np.isnan(decoded), np.isnan(self.ranges)):
            raise RuntimeError("ours: no-return mask not preserved")
        d = to_xyz(decoded, self.el, self.az) - to_xyz(self.ranges, self.el, self.az)
        return float(np.nanmax(np.linalg.norm(d, axis=-1), initial=0.0))


class _Draco:
    def __init__(self, scan, bits, draco):
        ranges, el, az = scan
        xyz = to_xyz(ranges, el, az)
        self.points = xyz[~np.isnan(ranges)].astype(np.float32)
        self.bits, self.draco = bits, draco

    def encode(self):
        return self.draco.encode(self.points, quantization_bits=self.bits, compression_level=7)

    def decode(self, data):
        return np.asarray(self.draco.decode(data).points, np.float32)

    def max_error(self, decoded):
        ordered_bytes = self.draco.encode(self.points, quantization_bits=self.bits,
                                          compression_level=7, preserve_order=True)
        ordered = np.asarray(self.draco.decode(ordered_bytes).points, np.float64)
        # the reordering encode also merges duplicate points, so compare the sets
        a, b = np.unique(ordered.astype(np.float32), axis=0), np.unique(decoded, axis=0)
        if a.shape != b.shape or not np.allclose(a, b, atol=1e-6):
            raise RuntimeError("draco: order-preserving decode differs from the reordered one")
        return float(np.linalg.norm(ordered - self.points, axis=1).max(initial=0.0))


class _Zstd:
    def __init__(self, scan):
        ranges, el, az = scan
        self.xyz = to_xyz(ranges, el, az).astype(np.float32)

    def encode(self):
        return zstandard.ZstdCompressor(level=3).compress(self.xyz.tobytes())

    def decode(self, data):
        raw = zstandard.ZstdDecompressor().decompress(data)
        return np.frombuffer(raw, np.float32).reshape(self.xyz.shape)

    def max_error(self, decoded):
        if not np.array_equal(decoded, self.xyz, equal_nan=True):
            raise RuntimeError("zstd: not lossless")
        return 0.0


def _machine() -> dict:
    from services.bench.machine import cpu_model, load_average

    model, load = cpu_model(), load_average()
    return {"cpu": model, "cores": os.cpu_count(), "load_average": load,
            "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__}


def measure(scans: list, repeats: int) -> tuple[dict, list[str]]:
    """Run every method on every scan ``repeats`` times, interleaved; summarise."""
    notes = []
    try:
        import DracoPy as draco  # bench-only extra
    except ImportError:
        draco = None
        notes.append("DracoPy not installed (pip install .[bench]): draco rows skipped")
    factories = {"ours": _Ours, "zstd": _Zstd}
    if draco is not None:
        factories["draco14"] = lambda s: _Draco(s, 14, draco)
        factories["draco16"] = lambda s: _Draco(s, 16, draco)
    coders = {name: [make(s) for s in scans] for name, make in factories.items()}
    times = {name: ([], [], [], []) for name in coders}
    last = {name: [None] * len(scans) for name in coders}
    for _ in range(repeats):
        for i in range(len(scans)):
            for name, per_scan in coders.items():
                coder = per_scan[i]
                c0, t0 = time.thread_time(), time.perf_counter()
                data = coder.encode()
                c1, t1 = time.thread_time(), time.perf_counter()
                decoded = coder.decode(data)
                c2, t2 = time.thread_time(), time.perf_counter()
                for k, dt in enumerate((t1 - t0, t2 - t1, c1 - c0, c2 - c1)):
                    times[name][k].append(dt)
                last[name][i] = (data, decoded)
    cells = scans[0][0].size
    out = {}
    for name in ["ours", "draco14", "draco16", "zstd"]:
        if name not in coders:
            continue
        sizes = [len(d) for d, _ in last[name]]
        errors = [c.max_error(dec) for c, (_, dec) in zip(coders[name], last[name])]
        out[name] = {"bytes": int(np.median(sizes)), "bits_per_point": 8 * float(
            np.median(sizes)) / cells, "encode_ms": 1e3 * float(np.median(times[name][0])),
            "decode_ms": 1e3 * float(np.median(times[name][1])), "max_error_m": max(errors),
            "encode_cpu_ms": 1e3 * float(np.median(times[name][2])),
            "decode_cpu_ms": 1e3 * float(np.median(times[name][3]))}
    return out, notes


def run(args: argparse.Namespace) -> int:
    if args.scan:
        scans, source = [load_scan(args.scan)], args.scan
    else:
        from services.bench.street_scene import street_scan
        rng = np.random.default_rng(args.seed)
        scans = [street_scan(rng) for _ in range(max(1, args.scans))]
        source = f"synthetic street scene x{len(scans)} (seed {args.seed})"
    methods, notes = measure(scans, max(1, args.repeats))
    ranges = scans[0][0]
    ours = methods["ours"]
    checks = {"bytes<=30000": ours["bytes"] <= TARGET_BYTES,
              "max_error<=5mm(+float32 rounding 1e-5 m)":
                  ours["max_error_m"] <= TARGET_ERROR_M + 1e-5,
              "encode+decode<=5ms": ours["encode_ms"] + ours["decode_ms"] <= TARGET_CODEC_MS}
    result = {"scan": {"source": source, "shape": list(ranges.shape),
                       "valid_fraction": float(np.mean([np.mean(~np.isnan(s[0]))
                                                        for s in scans]))},
              "machine": _machine(), "repeats": args.repeats, "methods": methods,
              "targets_met": checks, "notes": notes}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"scan: {source}, shape {ranges.shape[0]}x{ranges.shape[1]}, "
          f"{100 * result['scan']['valid_fraction']:.1f} % returns")
    m = result["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, load {m['load_average']}; medians of "
          f"{args.repeats} interleaved runs")
    print(f"{'method':<9}{'bytes':>10}{'bits/pt':>9}{'encode ms':>11}{'decode ms':>11}"
          f"{'(cpu ms)':>14}{'max err mm':>12}")
    for name, r in methods.items():
        cpu = f"{r['encode_cpu_ms']:.2f}/{r['decode_cpu_ms']:.2f}"
        print(f"{name:<9}{r['bytes']:>10}{r['bits_per_point']:>9.2f}{r['encode_ms']:>11.2f}"
              f"{r['decode_ms']:>11.2f}{cpu:>14}{1e3 * r['max_error_m']:>12.4f}")
    for name, ok in checks.items():
        print(f"target {name}: {'met' if ok else 'NOT met'}")
    for note in notes:
        print("note:", note)
    return 0
