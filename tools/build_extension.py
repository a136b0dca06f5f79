"""Build the extension zip(s) with the extension tool inside the bpy wheel (no Blender binary needed).

Downloads the runtime wheels (requirements/runtime.txt) for cp311 (Blender 4.5-5.0) and cp313 (5.1+) and for
Linux, macOS (arm64, x64) and Windows into ``wheels/`` (kept between runs as a cache; numpy is never bundled),
stages the extension with the manifest's ``platforms`` and ``wheels`` lists filled in, validates it, builds
one ``dist/coastal_swell-<version>-<platform>.zip`` per platform and validates each. Prints each zip's size.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTHONS = ("3.11", "3.13")
# Blender's platform names -> the pip platform tag to download for (the oldest each dependency has a wheel for)
PLATFORMS = {
    "linux-x64": "manylinux_2_28_x86_64",
    "macos-arm64": "macosx_12_0_arm64",
    "macos-x64": "macosx_10_15_x86_64",
    "windows-x64": "win_amd64",
}
PACKAGE_PATHS = ("__init__.py", "swell_addon", "blender", "operators", "ui")


def runtime_requirements() -> list[str]:
    lines = (ROOT / "requirements" / "runtime.txt").read_text().splitlines()
    return [ln.strip() for ln in lines if ln.strip() and not ln.startswith("#")]


def download(platform_tag: str, python: str) -> list[Path]:
    dest = ROOT / "wheels" / f"{platform_tag}-cp{python.replace('.', '')}"
    reqs = runtime_requirements()
    stamp = dest / ".complete"
    if not (stamp.exists() and stamp.read_text() == "\n".join(reqs)):
        dest.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "pip", "download", "-q", "--only-binary=:all:", "--no-deps",
               "--python-version", python, "--platform", platform_tag, "-d", str(dest), *reqs]
        subprocess.run(cmd, check=True)
        stamp.write_text("\n".join(reqs))
    return sorted(dest.glob("*.whl"))


def bl_pkg_paths():
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        sys.exit("error: the bpy wheel is not installed in this Python (run make setup)")
    base = Path(spec.origin).parent
    cli = glob.glob(str(base / "*" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"))
    tags = glob.glob(str(base / "*" / "scripts" / "modules" / "_bpy_internal" / "extensions" / "tags.py"))
    if not cli or not tags:
        sys.exit("error: the bpy wheel has no extension tool (blender_ext.py); is bpy >= 4.2 installed?")
    return cli[0], tags[0]


def stage(wheels: list[Path], platforms: list[str]) -> Path:
    out = ROOT / "build" / "extension"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    for p in PACKAGE_PATHS:
        src = ROOT / p
        if src.is_dir():
            shutil.copytree(src, out / p, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, out / p)
    (out / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(w, out / "wheels" / w.name)
    manifest = (ROOT / "blender_manifest.toml").read_text()
    listing = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    plats = ", ".join(f'"{p}"' for p in platforms)
    manifest = manifest.replace(
        "\n[permissions]", f"\nplatforms = [{plats}]\nwheels = [\n{listing},\n]\n\n[permissions]", 1
    )
    (out / "blender_manifest.toml").write_text(manifest)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORMS), help="default: all four")
    args = ap.parse_args(argv)
    names = sorted(args.platform or PLATFORMS)
    cli, tags = bl_pkg_paths()
    dist = ROOT / "dist"
    dist.mkdir(exist_ok=True)
    for old in dist.glob("coastal_swell-*.zip"):
        old.unlink()
    wheels = sorted({w.name: w for name in names for py in PYTHONS for w in download(PLATFORMS[name], py)}.values())
    src = stage(wheels, names)
    subprocess.run([sys.executable, cli, "validate", str(src), "--valid-tags", tags], check=True)
    # one zip per platform, each with only that platform's wheels (the tool picks them by their tags)
    subprocess.run([sys.executable, cli, "build", "--source-dir", str(src), "--output-dir", str(dist),
                    "--valid-tags", tags, "--split-platforms"], check=True,
                   env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    for z in sorted(dist.glob("coastal_swell-*.zip")):
        subprocess.run([sys.executable, cli, "validate", str(z), "--valid-tags", tags], check=True,
                       stdout=subprocess.DEVNULL)
        print(f"{z.relative_to(ROOT)}: {z.stat().st_size / 2**20:.1f} MiB, {len(zip_wheels(z))} wheels")
    return 0


def zip_wheels(path: Path) -> list[str]:
    import zipfile

    with zipfile.ZipFile(path) as z:
        return [n for n in z.namelist() if n.endswith(".whl")]


if __name__ == "__main__":
    sys.exit(main())
