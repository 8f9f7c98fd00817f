"""The repository stands alone: no file names the workplace's shared folder, and a wheel carries the
data sets and the pages (CONVENTIONS §12)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The outside folder the project must not read, spelled so that this file does not name it.
OUTSIDE = ("shared" + "/data", "/".join(("..", "shared")), "SHARED" + "_DATA")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".yml", ".yaml", ".cfg", ".ini", ".js", ".html", ".css", ".txt", ""}


def _tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, check=True,
                         capture_output=True, text=True).stdout.split("\n")
    return [REPO / f for f in out if f and (REPO / f).is_file()]


def test_no_source_names_the_shared_folder() -> None:
    offenders = []
    for path in _tracked_files():
        if path.suffix not in TEXT_SUFFIXES or path.stat().st_size > 2_000_000:
            continue
        text = path.read_text(errors="replace")
        offenders += [f"{path.relative_to(REPO)}: {word}" for word in OUTSIDE if word in text]
    assert offenders == []


def test_every_carried_source_has_its_licence_and_credit() -> None:
    data = REPO / "data"
    index = (data / "README.md").read_text()
    for folder in sorted(p for p in data.iterdir() if p.is_dir()):
        assert f"`{folder.name}/" in index, f"data/README.md does not list {folder.name}/"
        notes = [folder / "SOURCE.md", folder / "README.md"]
        assert any(n.is_file() and "icen" in n.read_text() for n in notes), f"{folder.name}: no licence"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    had_build = (REPO / "build").exists()
    try:
        subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-w", str(out), str(REPO)], check=True, capture_output=True, timeout=300)
    finally:
        if not had_build:  # setuptools builds in the source tree: leave the checkout as it was
            shutil.rmtree(REPO / "build", ignore_errors=True)
    (whl,) = out.glob("cloudnav-*.whl")
    return whl


def test_the_wheel_carries_the_data_sets_and_the_pages(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in (p.relative_to(REPO) for p in _tracked_files() if p.parts[len(REPO.parts)] in ("data", "web")):
        assert f"cloudnav/{rel.as_posix()}" in names


def test_an_installed_wheel_serves_the_pages_and_finds_the_data(wheel: Path, tmp_path: Path) -> None:
    """Installed into a folder of its own and run from elsewhere, with no checkout on the path."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                    str(wheel)], check=True, capture_output=True, timeout=300)
    probe = """
import sys
from fastapi.testclient import TestClient
import app.resources as r
from app.api.main import create_app
print(r.default_datasets_dir())
print(r.web_dir())
client = TestClient(create_app())
for page in ("dashboard", "riskmap", "plans", "robots"):
    resp = client.get(f"/{page}/")
    assert resp.status_code == 200 and "<html" in resp.text.lower(), (page, resp.status_code)
print("pages ok")
"""
    env = {**os.environ, "PYTHONPATH": str(target), "CLOUDNAV_DATA_DIR": str(tmp_path / "state")}
    run = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    datasets, web, ok = run.stdout.split("\n")[:3]
    assert Path(datasets) == target / "cloudnav" / "data"
    assert Path(web) == target / "cloudnav" / "web"
    assert ok == "pages ok"
    assert (Path(datasets) / "maps" / "g4s_office" / "g4s_y2.pgm").is_file()
