"""What one kernel launch costs on a device, the three ways the Simulator can issue one: a plain
``wp.launch`` from Python, a recorded launch replayed from Python (``record_cmd``), and a launch
inside a captured graph (a CUDA graph, or on the CPU Warp's captured launch list replayed in
C++). The kernel does nothing (one thread that returns), so the time is the launch's own.

    python benchmarks/launch_cost.py --device cpu [--launches 20000]
"""

from __future__ import annotations

import argparse
import time

import warp as wp


@wp.kernel(enable_backward=False)
def _nothing(a: wp.array(dtype=float)):
    i = wp.tid()
    if i > 1000000:  # (never: the launch is what is timed)
        a[0] = 1.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--launches", type=int, default=20000)
    a = ap.parse_args(argv)
    wp.config.quiet = True
    dev, n = a.device, a.launches
    arr = wp.zeros(1, dtype=float, device=dev)
    wp.launch(_nothing, dim=1, inputs=[arr], device=dev)  # (compiles and loads)
    cmd = wp.launch(_nothing, dim=1, inputs=[arr], device=dev, record_cmd=True)
    with wp.ScopedCapture(device=dev, force_module_load=False) as cap:
        for _ in range(100):
            wp.launch(_nothing, dim=1, inputs=[arr], device=dev)
    ways = {"wp.launch from Python": lambda: wp.launch(_nothing, dim=1, inputs=[arr], device=dev),
            "recorded launch from Python": cmd.launch,
            "in a captured graph (per launch)": lambda: wp.capture_launch(cap.graph)}
    for name, call in ways.items():
        reps = n // 100 if "graph" in name else n
        call()
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        for _ in range(reps):
            call()
        wp.synchronize_device(dev)
        per = (time.perf_counter() - t0) / (reps * (100 if "graph" in name else 1))
        print(f"{dev}: {name}: {per * 1e6:.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
