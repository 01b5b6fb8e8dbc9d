"""Where, when and how a result was produced: the manifest written beside it.

This module writes a run's device record (`device_description`) and is the one module
that reads one (`processor_platform`, `processor_model`, `device_label`, `device_count`)."""
from __future__ import annotations

import datetime
import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path

PACKAGES = ("jax", "jaxlib", "dm-haiku", "optax", "dm-control", "mujoco", "mujoco-mjx", "numpy")


def git_commit(path: Path | None = None) -> str:
    """The repository's commit, with ``-dirty`` when the work tree has changes."""
    cwd = path or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def package_versions() -> dict[str, str]:
    versions = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name, with its family and model numbers where the kernel gives them.
    A virtual machine's name can be the vendor's line alone ("AMD EPYC") on hosts whose
    speed and float rounding differ (two EPYC generations here trained DDPG more than four
    times apart): the numbers tell them apart. `cpuinfo`: /proc/cpuinfo's text (read if None)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name")
    if not name:
        return platform.processor() or platform.machine()
    if fields.get("cpu family") and fields.get("model"):
        return f"{name} (family {fields['cpu family']}, model {fields['model']})"
    return name


def device_description() -> dict[str, str]:
    import jax

    device = jax.devices()[0]
    import os

    return {"platform": device.platform, "device_kind": device.device_kind,
            "device_count": str(jax.device_count()), "cpu": cpu_model(),
            "cpu_count": str(os.cpu_count())}


def peak_memory_gib() -> float:
    """This process's peak resident memory so far, GiB (Linux reports KiB, macOS bytes).
    A process that ran several experiments reports the largest of them, or more."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (2**30 if sys.platform == "darwin" else 2**20), 3)


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def run_record(command: str, started: str, wall_time_s: float, **extra) -> dict:
    """Where, when and how a run was made: the one place a manifest's run fields are built
    (a training run, a trial group, an analysis)."""
    return {"command": command, "git_commit": git_commit(), "packages": package_versions(),
            "device": device_description(), "started": started, "finished": now(),
            "wall_time_s": round(wall_time_s, 2), "peak_memory_gib": peak_memory_gib(), **extra}


def processor_platform(device: dict | None) -> str | None:
    """The kind of device a group ran on (cpu, gpu, tpu), from its manifest's device
    record; a record without a platform says it through its device kind."""
    device = device or {}
    return device.get("platform") or device.get("device_kind")


def processor_model(device: dict | None) -> str | None:
    """The processor that ran a group, from its manifest's device record: the CPU's model
    where it trained on the CPU, else the accelerator's kind (the host's CPU does not do
    the arithmetic there). None where the record names neither."""
    device = device or {}
    if (processor_platform(device) or "cpu") == "cpu":
        return device.get("cpu") or device.get("device_kind")
    return device.get("device_kind")


def device_label(device: dict | None) -> str:
    """A device record in words: ``CPU: AMD EPYC, 2 cores`` or ``GPU: NVIDIA H100``."""
    device = device or {}
    if device.get("platform") == "cpu":
        return f"CPU: {device.get('cpu', '?')}, {device.get('cpu_count', '?')} cores"
    return f"{device.get('platform', '?').upper()}: {device.get('device_kind', '?')}"


def device_count(device: dict | None) -> int:
    """How many devices the run had (0 where its record does not say)."""
    return int((device or {}).get("device_count") or 0)
