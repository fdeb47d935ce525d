"""Exact DTW with warping path, 3-D random walks of 10,000 and 9,500 samples: iakt's kernel side
by side with dtaidistance's C implementation (and dtw-python), in the same run.

What each side computes:

- iakt: symmetric1 recursion ``D[i, j] = c(i, j) + min(D[i-1, j-1], D[i-1, j], D[i, j-1])`` with
  the L1 local cost ``c = sum_k |a_k - b_k|``; returns ``D[n-1, m-1]`` and the path as an array.
- dtaidistance 2.5.1 (``dtw_cc.warping_path_ndim``): the same recursion with the squared
  Euclidean local cost ``c = sum_k (a_k - b_k)^2`` (its C code has no L1; the other choice,
  Euclidean, adds a square root per cell); returns ``sqrt(D[n-1, m-1])`` and the path as a
  Python list of tuples (built inside the timed call). Per cell both do d subtractions, d
  abs-or-square and d additions. ``dtw_ndim.warping_path(..., use_c=True)`` would ignore
  ``inner_dist``, so the C function is called directly.
- The band: iakt admits ``min(0, n-m) - r <= i - j <= max(0, n-m) + r``; dtaidistance with
  ``window = r + 1`` admits exactly these cells. Checked at full size on 1-D series of zeros and
  ones, where ``|a - b| = (a - b)^2``: iakt's distance must equal dtaidistance's squared, and
  each side's path must cost that much under the other's local cost.
- dtw-python with ``dist_method="cityblock"`` and ``step_pattern="symmetric1"`` computes exactly
  iakt's distance; it builds dense matrices, so it is timed (and cross-checked) at 2,000 x 1,900.

Timing: each library runs in a fresh process; one untimed warm-up call of the full size, then the
best of ``REPEATS`` calls, wall-clock (the ratio) and the process's CPU time beside it (both sides
are single-threaded; other work on the machine inflates wall-clock time, CPU time much less).
Memory: the largest peak resident set of a timed call above the resident set just before it
(Linux: the peak is reset through /proc/self/clear_refs, then read from VmHWM).

Run: ``.venv/bin/python benchmarks/bench_dtw.py``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np

N, M = 10_000, 9_500
REPEATS = 5  # fewer (but at least 3) when the timed calls pass 10 s
BANDED_TARGET, UNBANDED_TARGET, UNBANDED_MIB = 3.0, 5.0, 150.0 * 1e6 / 2**20


def series(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return np.cumsum(rng.normal(size=(n, 3)), 0), np.cumsum(rng.normal(size=(m, 3)), 0)


def binary_series(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """1-D series of 0 and 1: there the L1 and the squared Euclidean local costs coincide."""
    rng = np.random.default_rng(1)
    return rng.integers(0, 2, (n, 1)).astype(np.float64), rng.integers(0, 2, (m, 1)).astype(np.float64)


def radius(window: float | None, n: int, m: int) -> int | None:
    return None if window is None else int(math.ceil(window * max(n, m)))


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


def _callable(which: str, A: np.ndarray, B: np.ndarray, window: float | None):
    """A zero-argument call returning ``(distance, path (L, 2))`` for one library."""
    n, m = len(A), len(B)
    r = radius(window, n, m)
    if which == "iakt":
        from iakt_cli.dtw import dtw_align

        def call():
            res = dtw_align(A, B, window)
            return res.distance, res.path

        return call
    if which == "dtaidistance":
        from dtaidistance import dtw, dtw_cc

        kw = {} if r is None else {"window": r + 1}
        a, b, settings = dtw.warping_path_args_to_c(A, B, **kw)

        def call():
            path, dist = dtw_cc.warping_path_ndim(a, b, ndim=A.shape[1], include_distance=True, **settings)
            return dist, path

        return call
    if which == "dtw-python":
        import dtw as dtwpy

        kw = {} if r is None else {"window_type": "sakoechiba", "window_args": {"window_size": r}}

        def call():
            res = dtwpy.dtw(A, B, dist_method="cityblock", step_pattern="symmetric1", **kw)
            return res.distance, np.c_[res.index1, res.index2]

        return call
    raise ValueError(which)


def child(which: str, window: float | None, n: int, m: int) -> dict[str, float]:
    """Time one library in this process: a warm-up call, then the best of REPEATS."""
    A, B = series(n, m)
    call = _callable(which, A, B, window)
    call()  # warm-up: loads compiled code, touches the allocator, not timed
    times: list[float] = []
    cpu: list[float] = []
    peak = 0.0
    while len(times) < REPEATS and not (len(times) >= 3 and sum(times) > 10.0):
        rss0 = _reset_peak()
        c0 = time.process_time()
        t0 = time.perf_counter()
        dist, path = call()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        peak = max(peak, (_status_kib("VmHWM") - rss0) / 1024.0)
        del path
    return {
        "seconds": min(times),
        "cpu_seconds": min(cpu),
        "runs": len(times),
        "peak_mib": peak,
        "distance": float(dist),
    }


def check_same_problem(window: float | None, n: int, m: int) -> dict[str, float]:
    """On 0/1 series (L1 = squared Euclidean): the two sides solve the same problem."""
    A, B = binary_series(n, m)
    d_ours, p_ours = _callable("iakt", A, B, window)()
    d_dtai, p_dtai = _callable("dtaidistance", A, B, window)()
    p_dtai = np.asarray(p_dtai, dtype=np.int64)
    r = radius(window, n, m)
    lo, hi = (-m, n) if r is None else (min(0, n - m) - r, max(0, n - m) + r)
    diff = p_dtai[:, 0] - p_dtai[:, 1]
    return {
        "ours": d_ours,
        "dtai_squared": float(d_dtai) ** 2,
        "cost_of_dtai_path": float(np.abs(A[p_dtai[:, 0]] - B[p_dtai[:, 1]]).sum()),
        "dtai_path_in_band": bool(diff.min() >= lo and diff.max() <= hi),
        "cost_of_our_path": float(((A[p_ours[:, 0]] - B[p_ours[:, 1]]) ** 2).sum()),
    }


def run(which: str, window: float | None, n: int = N, m: int = M) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", which, str(window), str(n), str(m)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-9)


def main() -> None:
    print(
        f"DTW with path, 3-D random walks, {N} x {M}; each library in its own process, best of "
        f"{REPEATS} (3 for calls over 3 s) after a warm-up call; peak memory of the call above the "
        "process before it."
    )
    print("  iakt: L1 local cost; dtaidistance C: squared Euclidean local cost (it has no L1), same cells")
    for window in (None, 0.1):
        label = "no band" if window is None else "10 % band"
        ours = run("iakt", window)
        dtai = run("dtaidistance", window)
        ratio = dtai["seconds"] / ours["seconds"]
        if window is None:
            ok = ratio >= UNBANDED_TARGET and ours["peak_mib"] < UNBANDED_MIB
            target = f"target >= {UNBANDED_TARGET:.0f}x and < 150 MB: {'met' if ok else 'NOT met'}"
        else:
            ok = ratio >= BANDED_TARGET
            target = f"target >= {BANDED_TARGET:.0f}x: {'met' if ok else 'NOT met'}"
        print(
            f"  {label:9s} iakt {ours['seconds']:.4f} s {ours['peak_mib']:5.0f} MiB | dtaidistance "
            f"{dtai['seconds']:.4f} s {dtai['peak_mib']:5.0f} MiB -> iakt {ratio:.1f}x faster ({target}); "
            f"CPU time {ours['cpu_seconds']:.4f} s vs {dtai['cpu_seconds']:.4f} s: "
            f"{dtai['cpu_seconds'] / ours['cpu_seconds']:.1f}x"
        )
    for window, (n, m) in ((0.1, (N, M)), (None, (2000, 1900))):
        c = check_same_problem(window, n, m)
        same = (
            _close(c["ours"], c["dtai_squared"])
            and _close(c["cost_of_dtai_path"], c["ours"])
            and _close(c["cost_of_our_path"], c["ours"])
            and c["dtai_path_in_band"]
        )
        label = "no band" if window is None else "10 % band"
        print(
            f"  same problem ({n} x {m} 1-D 0/1 series, {label}): iakt {c['ours']:.1f}, "
            f"dtaidistance^2 {c['dtai_squared']:.1f}, paths optimal for both and in the band: {same}"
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
