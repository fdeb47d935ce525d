"""Exact DTW with warping path, 3-D series of 10,000 and 9,500 samples: iakt's L1 kernel side by
side with dtaidistance's C implementation and dtw-python, in the same run.

- dtaidistance has no L1 local distance: it is timed with its (squared) Euclidean inner distance,
  so its distances are not comparable to ours. ``dtw_ndim.warping_path(..., use_c=True,
  inner_dist=...)`` in 2.5.1 ignores ``inner_dist``, so the C function is called directly.
- dtw-python with ``dist_method="cityblock"`` and ``step_pattern="symmetric1"`` computes exactly
  our distance; it builds dense matrices, so it is timed (and cross-checked) at 2,000 x 1,900.
- Each measurement runs in a fresh process. Memory is the peak resident set during the call
  above the resident set just before it (Linux: the peak is reset through /proc/self/clear_refs
  after imports and warm-up, then read from VmHWM).

Run: ``.venv/bin/python benchmarks/bench_dtw.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

N, M = 10_000, 9_500


def series(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return np.cumsum(rng.normal(size=(n, 3)), 0), np.cumsum(rng.normal(size=(m, 3)), 0)


def _status_kib(field: str) -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return float(line.split()[1])
    return float("nan")


def _reset_peak() -> float:
    """Reset VmHWM to the current RSS; returns the current RSS [KiB]."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    return _status_kib("VmRSS")


def child(which: str, window: float | None, n: int, m: int) -> dict[str, float]:
    A, B = series(n, m)
    if which == "iakt":
        from iakt_cli.dtw import dtw_align

        dtw_align(A[:20], B[:20], window)  # load the compiled kernel
        rss0 = _reset_peak()
        t0 = time.perf_counter()
        r = dtw_align(A, B, window)
        dt = time.perf_counter() - t0
        dist = r.distance
    elif which == "dtaidistance":
        from dtaidistance import dtw, dtw_cc

        kw = {} if window is None else {"window": int(np.ceil(window * max(n, m)))}
        a, b, settings = dtw.warping_path_args_to_c(A, B, **kw)
        rss0 = _reset_peak()
        t0 = time.perf_counter()
        _path, dist = dtw_cc.warping_path_ndim(a, b, ndim=3, include_distance=True, **settings)
        dt = time.perf_counter() - t0
    elif which == "dtw-python":
        import dtw as dtwpy

        kw = (
            {}
            if window is None
            else {
                "window_type": "sakoechiba",
                "window_args": {"window_size": int(np.ceil(window * max(n, m)))},
            }
        )
        rss0 = _reset_peak()
        t0 = time.perf_counter()
        dist = dtwpy.dtw(A, B, dist_method="cityblock", step_pattern="symmetric1", **kw).distance
        dt = time.perf_counter() - t0
    else:
        raise ValueError(which)
    peak = (_status_kib("VmHWM") - rss0) / 1024.0
    return {"seconds": dt, "peak_mib": peak, "distance": float(dist)}


def run(which: str, window: float | None, n: int = N, m: int = M) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", which, str(window), str(n), str(m)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def main() -> None:
    print(f"DTW with path, 3-D, {N} x {M} (peak memory of the call above the process before it):")
    idle = 0.0
    rows = {}
    for window in (None, 0.1):
        label = "no band" if window is None else "10 % band"
        ours = run("iakt", window)
        dtai = run("dtaidistance", window)
        rows[label] = (ours, dtai)
        print(f"  {label:9s} iakt L1        {ours['seconds']:.3f} s  {ours['peak_mib'] - idle:6.0f} MiB")
        print(
            f"  {label:9s} dtaidistance C {dtai['seconds']:.3f} s  {dtai['peak_mib'] - idle:6.0f} MiB"
            f"  (Euclidean)  -> iakt is {dtai['seconds'] / ours['seconds']:.2f}x faster"
            f" (target >= 3x; memory target < 150 MB without band)"
        )
    n2, m2 = 2000, 1900
    for window in (None, 0.1):
        ours = run("iakt", window, n2, m2)
        ref = run("dtw-python", window, n2, m2)
        same = abs(ours["distance"] - ref["distance"]) <= 1e-9 * abs(ref["distance"])
        print(
            f"  {n2} x {m2} {'no band' if window is None else '10 % band'}: dtw-python cityblock "
            f"{ref['seconds']:.3f} s vs iakt {ours['seconds']:.4f} s -> "
            f"{ref['seconds'] / ours['seconds']:.0f}x; distances equal: {same} "
            f"({ours['distance']:.6f} vs {ref['distance']:.6f})"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        w = None if sys.argv[3] == "None" else float(sys.argv[3])
        print(json.dumps(child(sys.argv[2], w, int(sys.argv[4]), int(sys.argv[5]))))
    else:
        main()
