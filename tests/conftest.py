import watermark  # noqa: F401 (first, before numpy: its AVX-512 loops off, watermark.portable_floats)

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


#: every similarity transform (and the file attack) a method must survive exactly: (attack, level)
SIMILARITIES = [
    ("rotate", {"degrees": 37.0, "axis": [0.3, -0.5, 0.8]}),
    ("rotate", {"degrees": -120.0, "axis": "random", "center": "centroid"}),
    ("translate", {"offset": [0.4, -1.3, 2.0]}),
    ("scale", {"factor": 0.37}),
    ("scale", {"factor": 3.1, "center": "centroid"}),
    ("similarity", {}),
    ("reorder", {}),
]


def read_tsv_rows(*paths) -> list[dict]:
    """The rows of every tab-separated table of ``paths`` that exists (``../shared/reference``:
    ``values.tsv`` and ``hard.tsv``, read together since ``../shared`` is read-only)."""
    import csv

    rows = []
    for path in paths:
        if Path(path).is_file():
            with open(path, newline="") as fh:
                rows += list(csv.DictReader(fh, delimiter="\t"))
    return rows


def shared_path(*parts) -> Path:
    """A file under ../shared, or skip the test with the reason."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} is absent (../shared is not beside the repository)")
    return p


@pytest.fixture(scope="session")
def cow():
    from watermark.mesh import load_mesh

    return load_mesh("pymeshlab:cow")


@pytest.fixture(scope="session")
def bunny():
    from watermark.mesh import load_mesh

    return load_mesh("pymeshlab:bunny")


@pytest.fixture(scope="session")
def sphere():
    import trimesh

    from watermark.mesh import Mesh

    s = trimesh.creation.icosphere(subdivisions=4)
    return Mesh(s.vertices, s.faces, "icosphere4")


# -- headless Chromium (the leaderboard page tests) ----------------------------------------------------
import shutil as _shutil  # noqa: E402
import subprocess as _subprocess  # noqa: E402

CHROMIUM = _shutil.which("chromium") or _shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium)")


def chromium(url: str, profile: Path, *extra: str) -> _subprocess.CompletedProcess:
    """Headless Chromium on ``url`` with its console logged to stderr."""
    return _subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={profile}",
                            "--enable-logging=stderr", "--v=0", *extra, url], capture_output=True, text=True, timeout=180)


def console(stderr: str) -> list[str]:
    """Every message the page wrote to the console (chromium logs them as CONSOLE lines)."""
    return [l for l in stderr.splitlines() if ":CONSOLE" in l]
