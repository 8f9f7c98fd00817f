"""Risk-map jobs that cannot succeed fail saying why, and harm nothing already stored — with the real API
and a real Celery worker (no drones: a cloud of the test's own).

* The disk fills while a new version is written: the riskmaps folder of the data dir is a real 1 MiB tmpfs
  (mounted by the test: it needs root, as CI has; without it the test says so and skips), filled up after
  the first version. The job fails naming "No space left on device", the first version's files and the
  raster the API serves stay byte-identical, no partial folder is left; with space again the same request
  succeeds.
* A census data set that covers only part of the requested area fails the job with a reason naming the
  file's extent and the area's (``GET /api/v1/riskmaps/{id}``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.integration.conftest import System, wait_until

pytestmark = pytest.mark.integration

# ~230 x 220 m in Milan at 10 m: a few hundred cells, a few hundred kB a version
TINY = {
    "area": {"bbox": [9.189, 45.463, 9.192, 45.465]},
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 50, "std": 5},
    "sources": {"population": {"kind": "census", "dataset": "milan_istat2021"}},
    "params": {"n_samples": 2000, "seed": 3},
    "label": "test disk full",
}


@contextmanager
def cloud(root: Path, redis_url: str, before_start=None) -> Iterator[System]:  # type: ignore[no-untyped-def]
    """The API and one worker on ``root``; ``before_start(system)`` runs first (e.g. to mount a folder)."""
    s = System(root, redis_url)
    try:
        if before_start is not None:
            before_start(s)
        s.start_api()
        s.start_worker()
        wait_until(lambda: s.http.get("/health").json()["checks"]["worker"]["ok"], 60, 0.5, "a worker")
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(60)}")
        raise
    finally:
        s.shutdown()


def wait_done(system: System, job_id: str, timeout_s: float = 60.0) -> dict:
    def done():  # type: ignore[no-untyped-def]
        j = system.http.get(f"/api/v1/riskmaps/{job_id}").json()
        return j if j["state"] in ("succeeded", "failed") else None

    return wait_until(done, timeout_s, 0.2, f"risk-map job {job_id} finished")


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _mount_tmpfs(where: Path, size: str) -> None:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        pytest.skip("a real full disk needs a tmpfs mount, which needs root (CI runs as root)")
    out = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs CAP_SYS_ADMIN): {out.stderr.strip()}")


def test_disk_full_while_writing_a_version_fails_the_job_and_keeps_the_old_one(tmp_path, redis_url):
    riskmaps = tmp_path / "data" / "riskmaps"
    mounted = False

    def mount(_s: System) -> None:
        nonlocal mounted
        _mount_tmpfs(riskmaps, "1m")
        mounted = True

    try:
        with cloud(tmp_path, redis_url, mount) as s:
            r = s.http.post("/api/v1/riskmaps", json=TINY)
            assert r.status_code == 202, r.text
            v1 = wait_done(s, r.json()["id"])
            assert v1["state"] == "succeeded", v1
            before = _digests(riskmaps / v1["id"])
            served = s.http.get(f"/api/v1/riskmaps/{v1['id']}/raster.tif")
            assert served.status_code == 200
            version_bytes = sum(p.stat().st_size for p in (riskmaps / v1["id"]).iterdir())
            # fill the disk: leave a few kB, less than one version needs
            free = shutil.disk_usage(riskmaps).free
            with open(riskmaps / "filler", "wb") as f:
                try:
                    f.write(b"\0" * max(0, free - 12 * 1024))
                    f.flush()
                except OSError:
                    pass
            left = shutil.disk_usage(riskmaps).free
            assert left < version_bytes, (left, version_bytes)

            r = s.http.put(f"/api/v1/riskmaps/{v1['id']}/population",
                           json={"kind": "uniform", "density_ppl_per_m2": 0.01})
            assert r.status_code == 202, r.text
            v2 = wait_done(s, r.json()["id"])
            assert v2["state"] == "failed", v2
            assert "No space left on device" in v2["error"]["reason"], v2["error"]
            print(f"version {version_bytes} B, {left} B free: {v2['error']['reason']}")
            # the old version is untouched, still served byte for byte; nothing partial is left
            assert _digests(riskmaps / v1["id"]) == before
            again = s.http.get(f"/api/v1/riskmaps/{v1['id']}/raster.tif")
            assert again.status_code == 200 and again.content == served.content
            assert sorted(p.name for p in riskmaps.iterdir()) == sorted(["filler", v1["id"]])
            assert s.http.get(f"/api/v1/riskmaps/{v2['id']}/raster.tif").status_code == 409  # failed: no map
            # space again: the same request succeeds
            (riskmaps / "filler").unlink()
            r = s.http.put(f"/api/v1/riskmaps/{v1['id']}/population",
                           json={"kind": "uniform", "density_ppl_per_m2": 0.01})
            assert r.status_code == 202 and r.json()["id"] == v2["id"], r.text
            assert wait_done(s, v2["id"])["state"] == "succeeded"
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(riskmaps)], check=False)


def test_a_census_file_that_covers_part_of_the_area_fails_the_job_naming_both_extents(tmp_path, redis_url):
    # the ISTAT grid ends at UTM 32N x = 477000 m (lon ~8.7054 here, where it has cells): this area
    # straddles its west edge
    body = {**TINY, "area": {"bbox": [8.700, 45.537, 8.712, 45.541]}, "cell_size_m": 20,
            "label": "test census edge"}
    with cloud(tmp_path, redis_url) as s:
        r = s.http.post("/api/v1/riskmaps", json=body)
        assert r.status_code == 202, r.text
        job = wait_done(s, r.json()["id"])
        assert job["state"] == "failed", job
        err = job["error"]
        assert err["field"] == "sources.population"
        reason = err["reason"]
        print(reason)
        assert reason.startswith("census milan_istat2021 does not cover the requested area (")
        assert "% of its cells lie outside the file)" in reason
        assert "x 477000..543500, y 5.001e+06..5.0545e+06 in EPSG:32632" in reason
        area = "the area's is E -470..470 m, N -230..230 m (lon 8.69998..8.71202, lat 45.53693..45.54107)"
        assert area in reason
        assert s.http.get(f"/api/v1/riskmaps/{job['id']}/raster.tif").status_code == 409
