"""Slider-to-pixels latency of the editor: a slider change until the frame showing it.

Run (needs a display; here under Xvfb)::

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_gui_latency.py

It opens the real window on a preset, drives an attribute slider with the ImGui Test
Engine (a press-and-drag in small steps, like a user), and for each step measures the
time from the slider's value change (the moment the UI submits the edit) to the end of
the first frame whose viewport picture was rendered from the new material, checking
that the viewport's pixels did change. (The panel shows one screen texture; an edit
that arrives late in a frame is rendered by one pass of the quick tier and copied into
that texture before ImGui draws, so the measured frame does show the new pixels.)
It prints one JSON object: the median and 90th percentile latency, the parts of it
(solve, reconstruction, upload, one sample pass, frame), the GL renderer, and the
ratio of the median to a 100 ms interactivity goal.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import numpy as np

GOAL_MS = 100.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="blue-fabric")
    parser.add_argument("--attribute", default="metallic")
    parser.add_argument("--steps", type=int, default=24, help="drag steps measured")
    args = parser.parse_args(argv)

    from imgui_bundle import imgui
    from imgui_bundle.immapp import testing

    from brdfedit.gui import backend
    from brdfedit.gui.app import build_runner
    from brdfedit.gui.settings import Settings
    from brdfedit.gui.state import AppState

    state = AppState(initial_source=args.preset)
    state.prefs.settings = Settings()
    state.prefs.remember = False
    state.prefs.autosave_enabled = False
    params, addons = build_runner(state, ini=False)
    out: dict[str, Any] = {}

    def wait(ctx: Any, condition: Any, timeout: float) -> None:
        deadline = time.perf_counter() + timeout
        while not condition():
            if time.perf_counter() > deadline:
                raise RuntimeError("timed out")
            ctx.yield_()

    def settled() -> bool:
        worker, snap, vp = state.worker, state.snap, state.viewport
        return bool(
            worker is not None
            and not worker.busy
            and snap is not None
            and vp is not None
            and state.view.uploaded_table_seq == snap.table_seq
            and vp.displayed_version == state.view.uploaded_table_seq
        )

    def picture(ctx: Any) -> np.ndarray:
        # Read on the window's thread (it owns GL); compare at a fixed size since the
        # render size adapts to the machine.
        from PIL import Image

        state.view.picture_request = True
        wait(ctx, lambda: not state.view.picture_request, 10.0)
        image = Image.fromarray(state.view.picture).convert("RGB")
        return np.asarray(image.resize((64, 64)), dtype=np.int16)

    def body(ctx: Any) -> None:
        wait(ctx, lambda: state.ready, 900.0)
        wait(ctx, settled, 60.0)
        for _ in range(10):  # let the picture refine a little, as a user would see it
            ctx.yield_()
        ref = f"//Attributes/{backend.DISPLAY_NAMES[args.attribute]}"
        ctx.item_input_value(ref, 0.15)
        wait(ctx, settled, 60.0)
        latencies: list[float] = []
        changed: list[bool] = []
        parts: dict[str, list[float]] = {"solve": [], "reconstruct": [], "upload": [], "frame": []}
        info = ctx.item_info(ref)
        rect = info.rect_full
        y = 0.5 * (rect.min.y + rect.max.y)
        ctx.mouse_move_to_pos(imgui.ImVec2(rect.min.x + 0.2 * (rect.max.x - rect.min.x), y))
        ctx.mouse_down(0)
        width = rect.max.x - rect.min.x
        for step in range(args.steps):
            before = picture(ctx)
            done = len(state.frame.latency.results_ms)
            fraction = 0.2 + 0.6 * (step + 1) / args.steps
            ctx.mouse_move_to_pos(imgui.ImVec2(rect.min.x + fraction * width, y))
            wait(ctx, lambda n=done: len(state.frame.latency.results_ms) > n, 30.0)
            latencies.append(state.frame.latency.results_ms[-1])
            after = picture(ctx)
            changed.append(bool(np.abs(after - before).max() > 0))
            snap = state.snap
            parts["solve"].append(snap.solve_ms)
            parts["reconstruct"].append(snap.reconstruct_ms)
            parts["upload"].append(state.viewport.upload_ms)
            parts["frame"].append(state.frame.ms)
            wait(ctx, settled, 30.0)
        ctx.mouse_up(0)
        wait(ctx, settled, 60.0)
        lat = np.array(latencies)
        # Where the measured frames' time went (Python side; the rest is ImGui and GL).
        names = sorted({k for d in state.frame.latency.parts_ms for k in d})
        frame_parts = {
            k: round(float(np.median([d.get(k, 0.0) for d in state.frame.latency.parts_ms])), 1)
            for k in names
        }
        out.update(
            preset=args.preset,
            attribute=args.attribute,
            steps=len(latencies),
            pixels_changed=int(sum(changed)),
            latency_ms_median=round(float(np.median(lat)), 1),
            latency_ms_p90=round(float(np.percentile(lat, 90)), 1),
            latency_ms_max=round(float(lat.max()), 1),
            solve_ms_median=round(float(np.nanmedian(parts["solve"])), 2),
            reconstruct_ms_median=round(float(np.nanmedian(parts["reconstruct"])), 1),
            upload_ms_median=round(float(np.median(parts["upload"])), 1),
            frame_ms_median=round(float(np.median(parts["frame"])), 1),
            frame_parts_ms_median=frame_parts,
            render_size=list(state.viewport.size),
            quick_size=list(state.viewport.quick.size),
            gl_renderer=state.gl_renderer,
            display_path=state.display_mode.reason,
            load_average=[round(v, 2) for v in os.getloadavg()],
            ratio_median_to_goal_100ms=round(float(np.median(lat)) / GOAL_MS, 2),
        )

    testing.run(
        test_function=body,
        runner_params=params,
        add_ons_params=addons,
        run_speed=testing.TestRunSpeed.normal,
    )
    print(json.dumps(out, indent=2))
    return 0 if out and out["pixels_changed"] == out["steps"] else 1


if __name__ == "__main__":
    sys.exit(main())
