"""Memory estimates, and the check that a scene fits its device before anything is allocated.

:meth:`sdfdem.SceneBuilder.memory_estimate` adds up the bytes of every buffer a simulator allocates
(the state and its rollback copy, the model, the pair list and its contact history, the wall
history, the hash grid, the SDF grids and nodes); :meth:`~sdfdem.SceneBuilder.build` compares it with
the memory free on the device and refuses a scene that does not fit, naming the estimate and the
fix. ``sdfdem run SCENE --dry-run`` prints it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from .errors import InputError

#: Share of the free memory a scene may take (the rest: Warp's kernels, graphs, the allocator's slack).
USABLE_FRACTION = 0.9
GIB = float(1 << 30)


def available_bytes(device) -> tuple[int | None, str]:
    """Free memory of ``device`` [bytes] and where the figure comes from; None when unknown."""
    if device is not None and getattr(device, "is_cuda", False):
        return int(device.free_memory), f"free on {device.alias} ({device.name})"
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, "available host memory (/proc/meminfo)"
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "free host memory"
    except (ValueError, OSError, AttributeError):
        return None, "unknown"


def check_fits(what: str, needed: int, device, fix: str) -> None:
    """Refuse ``needed`` bytes that exceed the usable free memory of ``device`` (CPU: the host's)."""
    free, source = available_bytes(device)
    if free is None or needed <= USABLE_FRACTION * free:
        return
    raise InputError(f"{what} needs about {needed / GIB:.3g} GiB, more than {USABLE_FRACTION:.0%} of the "
                     f"{free / GIB:.3g} GiB {source}; {fix}")


@dataclass
class MemoryEstimate:
    """Bytes a simulator of one scene allocates, by part (device memory; the host's on the CPU)."""

    parts: dict[str, int] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)
    """What each part counts (e.g. ``"1596 x 24 slots x 136 B"``)."""

    @property
    def total(self) -> int:
        return int(sum(self.parts.values()))

    def add(self, name: str, nbytes: float, note: str = "") -> None:
        self.parts[name] = self.parts.get(name, 0) + int(nbytes)
        if note:
            self.notes[name] = note

    def __str__(self) -> str:
        width = max(len(k) for k in self.parts) if self.parts else 0
        lines = [f"  {k:<{width}}  {v / 2**20:10.3f} MiB  {self.notes.get(k, '')}".rstrip()
                 for k, v in self.parts.items()]
        lines.append(f"  {'total':<{width}}  {self.total / 2**20:10.3f} MiB")
        return "\n".join(lines)


__all__ = ["MemoryEstimate", "available_bytes", "check_fits", "USABLE_FRACTION"]
