"""numba's cache directory follows the package's sources (iakt_cli.numba_cache): an edited
constant in one module reaches the compiled functions of the others that use it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from iakt_cli import numba_cache


def _package(root: Path, k: float) -> Path:
    pkg = root / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(
        f"import numba\nK = {k}\n@numba.njit(cache=True)\ndef f(x):\n    return K * x\n"
    )
    (pkg / "b.py").write_text(
        "import numba\nfrom pkg.a import f\n@numba.njit(cache=True)\ndef g(x):\n    return f(x) + 1.0\n"
    )
    return pkg


def test_the_directory_changes_with_any_source_and_importing_deletes_nothing(tmp_path, monkeypatch):
    pkg = _package(tmp_path, 2.0)
    d1 = numba_cache.cache_dir(pkg, numba_cache.sources_digest(pkg))
    assert d1 == pkg / "__pycache__" / d1.name and d1.name.startswith("numba-")
    assert numba_cache.sources_digest(pkg) == numba_cache.sources_digest(pkg)  # stable
    (pkg / "a.py").write_text((pkg / "a.py").read_text().replace("K = 2.0", "K = 3.0"))
    d2 = numba_cache.cache_dir(pkg, numba_cache.sources_digest(pkg))
    assert d2 != d1
    d1.mkdir(parents=True)
    beside = pkg / "__pycache__" / "a.f-3.py311.nbi"  # numba's own place, before numba_cache
    beside.write_bytes(b"old")
    kept = pkg / "__pycache__" / "a.cpython-311.pyc"
    kept.write_bytes(b"pyc")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setitem(sys.modules, "numba", None)  # as if numba were not imported yet
    numba_cache.use(pkg)
    assert os.environ["NUMBA_CACHE_DIR"] == str(d2)
    assert d1.exists() and beside.exists() and kept.exists()  # an import removes no files


def test_a_constant_edited_in_a_callee_module_reaches_the_cached_caller(tmp_path):
    """numba alone keeps g's cached code (b.py unchanged) with a.py's old constant; with the
    cache directory named by the sources, the edit takes effect."""
    pkg = _package(tmp_path, 2.0)
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from pathlib import Path\n"
        "import os\n"
        "from iakt_cli import numba_cache\n"  # (iakt_cli's own directory: not this package's)
        "os.environ.pop('NUMBA_CACHE_DIR')\n"
        "if sys.argv[1] == 'keyed': numba_cache.use(Path(%r))\n"
        "import pkg.b\n"
        "print(pkg.b.g(1.0))\n"
    ) % (str(tmp_path), str(pkg))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}

    def run(mode: str) -> float:
        out = subprocess.run([sys.executable, "-c", code, mode], env=env, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        return float(out.stdout.strip().splitlines()[-1])

    assert run("plain") == 3.0  # compiled and cached beside the sources with K = 2
    (pkg / "a.py").write_text((pkg / "a.py").read_text().replace("K = 2.0", "K = 5.0"))
    assert run("plain") == 3.0  # numba's own check: b.py did not change, g keeps K = 2
    assert run("keyed") == 6.0  # the edit reaches g
    assert run("keyed") == 6.0  # and stays cached
