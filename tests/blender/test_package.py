"""The zips: one per platform, each with cp311 and cp313 wheels of every runtime dependency, valid for Blender;
the Linux one runs with only its own bundled wheels."""

import glob
import importlib.util
import json
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEPS = ("scikit_image", "scipy", "networkx", "pillow", "imageio", "tifffile", "packaging", "lazy_loader", "openexr")
PLATFORMS = {"linux_x64": "manylinux", "macos_arm64": "macosx", "macos_x64": "macosx", "windows_x64": "win_amd64"}


def zips():
    return {Path(z).stem.rsplit("-", 1)[-1]: Path(z) for z in glob.glob(str(ROOT / "dist" / "coastal_swell-*.zip"))}


def test_one_zip_per_platform_with_both_pythons_and_no_numpy():
    found = zips()
    assert set(found) == set(PLATFORMS)
    for plat, path in found.items():
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
        wheels = [Path(n).name.lower() for n in names if n.endswith(".whl")]
        assert not any(w.startswith("numpy") for w in wheels)
        for dep in DEPS:
            mine = [w for w in wheels if w.startswith(dep + "-")]
            assert mine, (plat, dep)
            binary = [w for w in mine if "none-any" not in w]
            if binary:
                assert {tag for w in binary for tag in ("cp311", "cp313") if f"-{tag}-" in w} == {"cp311", "cp313"}
                assert all(PLATFORMS[plat] in w for w in binary), (plat, binary)
        assert not any(n.startswith(("tests/", "bench/", "docs/", ".ci/", "tools/")) for n in names)
        assert "blender_manifest.toml" in names and "swell_addon/pipeline.py" in names


def test_zips_pass_blenders_validator():
    spec = importlib.util.find_spec("bpy")
    base = Path(spec.origin).parent
    cli = next(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    tags = next(base.glob("*/scripts/modules/_bpy_internal/extensions/tags.py"))
    for path in zips().values():
        r = subprocess.run([sys.executable, str(cli), "validate", str(path), "--valid-tags", str(tags)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr


def test_linux_zip_runs_on_its_own_bundled_wheels():
    r = subprocess.run([sys.executable, str(Path(__file__).with_name("bundled_check.py")), str(zips()["linux_x64"])],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1])
    for name, where in out["where"].items():
        assert where and where.startswith(out["user"]), (name, where)
    assert out["keys"] == 1 + 6
