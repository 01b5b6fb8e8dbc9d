"""Pack this project's runtime packages for a machine that cannot reach a package index.

A cluster's compute nodes, or a borrowed accelerator, often have Python and JAX but no
network. This writes one archive of the packages that training needs and that machine
lacks, installed for its Python (binary wheels only, at the versions installed here), with
what training never loads left out (dm_control's locomotion suite and the dog's meshes,
MuJoCo's browser viewer), so that it travels small:

    python scripts/offline_bundle.py bundle.tar.gz --python-version 3.12 --skip jax jaxlib numpy
    # there:
    mkdir site && tar xzf bundle.tar.gz -C site && PYTHONPATH=site:. python -m ddpg ...

`--skip` names packages that machine already has (with their own dependencies, which are
skipped too unless something else needs them). The archive holds a list of what it packed.
"""
from __future__ import annotations

import argparse
import importlib.metadata as metadata
import json
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

# What the project's code imports at run time: the core dependencies of pyproject.toml.
ROOTS = ("jax", "jaxlib", "dm-haiku", "optax", "dm-control", "mujoco", "mujoco-mjx",
         "numpy", "pyyaml", "tqdm", "filelock")
# Needed only by what training never touches: MuJoCo's browser viewer (and its server),
# and the mazes of dm_control's locomotion tasks.
NEVER_LOADED = ("mujoco-studio", "mujoco-studio-wasm", "websockets", "labmaze")
# Paths inside the installed packages that training never reads (dm_control's suite loads
# each domain's files only when that domain's task is made).
TRIMMED = ("dm_control/locomotion", "dm_control/suite/dog_assets", "dm_control/suite/dog.xml")
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_24_x86_64",
             "manylinux_2_17_x86_64", "manylinux2014_x86_64")


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(roots, skip, python_version: str) -> dict[str, str]:
    """name -> installed version of `roots` and their run-time dependencies (no extras),
    for the target Python, leaving out `skip` and what only `skip` needs."""
    from packaging.markers import Marker
    from packaging.requirements import Requirement

    environment = {"python_version": python_version, "python_full_version": python_version + ".0",
                   "extra": ""}
    skip = {canonical(s) for s in skip} | {canonical(s) for s in NEVER_LOADED}
    found, todo = {}, [canonical(r) for r in roots]
    while todo:
        name = todo.pop()
        if name in found or name in skip:
            continue
        try:
            distribution = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            raise ValueError(f"{name}: not installed here, so its version is unknown; "
                             f"install the project first (make .venv/bin/.installed)") from None
        found[name] = distribution.version
        for text in distribution.requires or ():
            requirement = Requirement(text)
            if requirement.marker and not Marker(str(requirement.marker)).evaluate(environment):
                continue
            todo.append(canonical(requirement.name))
    return dict(sorted(found.items()))


def install(packages: dict[str, str], target: Path, python_version: str) -> None:
    """The packages' binary wheels for that Python, unpacked into `target`."""
    platforms = [arg for p in PLATFORMS for arg in ("--platform", p)]
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--only-binary=:all:", "--python-version", python_version, *platforms,
                    "--target", str(target),
                    *(f"{name}=={version}" for name, version in packages.items())], check=True)


def trim(target: Path) -> None:
    for relative in TRIMMED:
        path = target / relative
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    for cache in list(target.rglob("__pycache__")):
        shutil.rmtree(cache, ignore_errors=True)
    shutil.rmtree(target / "bin", ignore_errors=True)  # console scripts with this machine's paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("archive", type=Path, help="the .tar.gz to write")
    parser.add_argument("--python-version", default=f"{sys.version_info[0]}.{sys.version_info[1]}",
                        help="the Python of the machine it is for (default: this one's)")
    parser.add_argument("--skip", nargs="*", default=(),
                        help="packages that machine has already")
    args = parser.parse_args(argv)
    if not re.fullmatch(r"3\.\d+", args.python_version):
        parser.error(f"--python-version: must read like 3.12, got {args.python_version!r}")
    try:
        packages = closure(ROOTS, args.skip, args.python_version)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "site"
        install(packages, target, args.python_version)
        trim(target)
        (target / "offline_bundle.json").write_text(json.dumps(
            {"python_version": args.python_version, "packages": packages}, indent=1) + "\n")
        with tarfile.open(args.archive, "w:gz") as tar:
            for path in sorted(target.iterdir()):
                tar.add(path, arcname=path.name)
    size = args.archive.stat().st_size / 2**20
    print(f"packed {len(packages)} packages for Python {args.python_version} into "
          f"{args.archive} ({size:.1f} MiB): {', '.join(packages)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
