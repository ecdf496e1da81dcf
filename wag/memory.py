"""The memory a setting implies, checked before anything is allocated: a particle count, a
panorama size, a seed range whose arrays would not fit in this machine's memory is refused with
one line that names it, instead of a numpy traceback or the kernel's OOM killer.

Pure (no wag imports): the filter and the configuration checks both use it.
"""

from __future__ import annotations

import os

#: A container's memory limit (cgroup v2), when it has one.
CGROUP_LIMIT = "/sys/fs/cgroup/memory.max"


def host_memory_bytes() -> int | None:
    """The memory this process may use, in bytes: the machine's physical memory, or a
    container's smaller limit; ``None`` where the system does not say."""
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
        have = int(pages) * int(size) if pages > 0 and size > 0 else None
    except (ValueError, OSError, AttributeError):
        have = None
    try:
        with open(CGROUP_LIMIT) as fh:
            limit = fh.read().strip()
    except OSError:
        return have
    if limit.isdigit() and int(limit) > 0:
        return int(limit) if have is None else min(have, int(limit))
    return have


def human_bytes(n: float) -> str:
    """``1536`` -> ``"1.5 KiB"``; ``8e14`` -> ``"728 TiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError("unreachable")


def too_big(need_bytes: float, memory_bytes: int | None = None) -> str | None:
    """Why ``need_bytes`` cannot be allocated here (``"needs about 728 TiB of memory; this
    machine has 125 GiB"``), or ``None`` when it fits (or the memory is unknown).
    ``memory_bytes``: the machine's memory (default :func:`host_memory_bytes`)."""
    have = host_memory_bytes() if memory_bytes is None else memory_bytes
    if have is None or need_bytes <= have:
        return None
    return f"needs about {human_bytes(need_bytes)} of memory; this machine has {human_bytes(have)}"
