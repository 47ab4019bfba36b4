"""Device choice: "cpu", "cuda", "cuda:N" or "auto" (CUDA when a GPU is present, else CPU)."""

from __future__ import annotations

import warp as wp

_initialized = False


def init_warp(quiet: bool = True) -> None:
    global _initialized
    if not _initialized:
        wp.config.quiet = quiet
        wp.init()
        _initialized = True


def resolve_device(device: str | None = "auto") -> str:
    """Return a Warp device name for a user's device choice, or raise ValueError."""
    init_warp()
    choice = "auto" if device is None else str(device).strip().lower()
    if choice == "auto":
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    if choice == "cpu":
        return "cpu"
    if choice == "cuda" or choice.startswith("cuda:"):
        if not wp.is_cuda_available():
            raise ValueError(f"device={device!r}: no CUDA device is available here (use 'cpu' or 'auto')")
        index = 0 if choice == "cuda" else choice.split(":", 1)[1]
        try:
            index = int(index)
        except ValueError:
            raise ValueError(f"device={device!r}: expected 'cuda:N' with an integer N") from None
        n = wp.get_cuda_device_count()
        if not 0 <= index < n:
            raise ValueError(f"device={device!r}: CUDA device index must be in [0, {n - 1}]")
        return f"cuda:{index}"
    raise ValueError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got {device!r}")


def device_description(device: str) -> str:
    """A human-readable name of the device (the card's name for CUDA, the CPU model otherwise)."""
    init_warp()
    if device.startswith("cuda"):
        return f"{device} ({wp.get_device(device).name})"
    import platform

    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"cpu ({name})"
