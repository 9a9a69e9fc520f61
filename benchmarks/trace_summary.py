"""Where one physics step's time goes, from a ``benchmarks/physics.py --profile`` trace.

    python benchmarks/trace_summary.py PROFILE_DIR [--json OUT.json] [--top 15]

PROFILE_DIR is one row's folder (``--profile DIR`` writes ``DIR/<model>_b<batch>``, with a
``profile_meta.json`` that gives the physics steps traced) or any folder above trace files. The
script reads the Chrome/Perfetto trace JSON that ``jax.profiler`` writes
(``plugins/profile/<run>/*.trace.json.gz``, or ``perfetto_trace.json.gz``); where there is none
(a jax whose profiler writes only the XSpace), it reads ``*.xplane.pb`` through
``jax.profiler.ProfileData``. Either way it prints, and writes as JSON:

- device kernels per physics step, kernel time against wall time (the annotated repetitions);
- the longest kernels by total time (name, count, total ms);
- device-to-host copies and host-side stream / event synchronisations per step: on a GPU each
  data-dependent while-loop iteration (MJX's solver loop) copies its condition to the host and
  waits for it, so these count the host round trips that no kernel speed-up removes.

A CPU trace has no device planes: then the summary is of the host's XLA ops instead (the same
table, over the host threads' events), so the script can be checked without a GPU.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
from pathlib import Path

#: Device planes (Perfetto processes) look like "/device:GPU:0" in jax traces.
DEVICE_RE = re.compile(r"/device:(GPU|TPU)", re.IGNORECASE)
#: Kernel lines are the CUPTI stream lines ("Stream #13(Compute)"); other device lines ("XLA Ops",
#: "XLA Modules", "Steps", ...) are derived from them and would count each kernel twice.
STREAM_RE = re.compile(r"^Stream", re.IGNORECASE)
#: Where a jax names its lines otherwise: every device line but these derived ones.
DERIVED_RE = re.compile(r"XLA (Ops|Modules|TraceMe)|Steps|Framework|Source|TensorFlow", re.I)
MEMCPY_RE = re.compile(r"memcpy|memset", re.IGNORECASE)
D2H_RE = re.compile(r"d2h|dtoh|devicetohost|device to host", re.IGNORECASE)
#: CUDA driver / runtime calls that block the host on the device.
SYNC_RE = re.compile(
    r"^(cu|cuda)(StreamSynchronize|CtxSynchronize|EventSynchronize|DeviceSynchronize)", re.I
)
HOST_D2H_CALL_RE = re.compile(r"^(cu|cuda)Memcpy.*(DtoH|D2H|DeviceToHost)", re.IGNORECASE)
#: Host events that are the profiler's or Python's, not XLA's work.
HOST_SKIP_RE = re.compile(r"^(physics_rep_|\$|ThreadpoolListener|TraceMe|PjRt|ProfilerSession)")


def _find(root: Path, pattern: str) -> list[Path]:
    return sorted(root.rglob(pattern), key=lambda p: p.stat().st_mtime)


def events_from_json(path: Path) -> list[dict]:
    """Complete events as dicts of process, thread, name, ts, dur (microseconds), args."""
    with gzip.open(path, "rt") as fp:
        trace = json.load(fp)
    raw = trace["traceEvents"] if isinstance(trace, dict) else trace
    procs, threads = {}, {}
    for ev in raw:
        if ev.get("ph") == "M" and ev.get("name") == "process_name":
            procs[ev.get("pid")] = ev.get("args", {}).get("name", "")
        elif ev.get("ph") == "M" and ev.get("name") == "thread_name":
            threads[(ev.get("pid"), ev.get("tid"))] = ev.get("args", {}).get("name", "")
    out = []
    for ev in raw:
        if ev.get("ph") != "X":
            continue
        out.append(
            {
                "process": procs.get(ev.get("pid"), str(ev.get("pid"))),
                "thread": threads.get((ev.get("pid"), ev.get("tid")), str(ev.get("tid"))),
                "name": ev.get("name", ""),
                "ts": float(ev.get("ts", 0.0)),
                "dur": float(ev.get("dur", 0.0)),
                "args": ev.get("args", {}),
            }
        )
    return out


def events_from_xplane(path: Path) -> list[dict]:
    """The same events from an XSpace protobuf, through jax's own reader."""
    from jax.profiler import ProfileData  # only here: the JSON path needs no jax

    data = ProfileData.from_file(str(path))
    out = []
    for plane in data.planes:
        for line in plane.lines:
            for ev in line.events:
                out.append(
                    {
                        "process": plane.name,
                        "thread": line.name,
                        "name": ev.name,
                        "ts": ev.start_ns / 1e3,
                        "dur": ev.duration_ns / 1e3,
                        "args": {k: str(v) for k, v in ev.stats},
                    }
                )
    return out


def load(root: Path) -> tuple[list[dict], Path]:
    for pattern in ("*.trace.json.gz", "perfetto_trace.json.gz"):
        found = _find(root, pattern)
        if found:
            return events_from_json(found[-1]), found[-1]
    found = _find(root, "*.xplane.pb")
    if found:
        return events_from_xplane(found[-1]), found[-1]
    raise FileNotFoundError(
        f"no *.trace.json.gz, perfetto_trace.json.gz or *.xplane.pb under {root}"
    )


def _top(events: list[dict], n: int) -> list[dict]:
    total, count = collections.Counter(), collections.Counter()
    for ev in events:
        total[ev["name"]] += ev["dur"]
        count[ev["name"]] += 1
    return [
        {"name": name, "count": count[name], "total_ms": us / 1e3}
        for name, us in total.most_common(n)
    ]


def summarise(events: list[dict], meta: dict, top: int = 15) -> dict:
    prefix = meta.get("annotation_prefix", "physics_rep_")
    reps = [ev for ev in events if ev["name"].startswith(prefix)]
    steps = meta.get("steps_per_repetition", 0) * max(len(reps), 1) or None
    if reps:  # only what ran inside the timed repetitions
        lo = min(ev["ts"] for ev in reps)
        hi = max(ev["ts"] + ev["dur"] for ev in reps)
        events = [ev for ev in events if ev["ts"] >= lo and ev["ts"] + ev["dur"] <= hi]
        wall_us = sum(ev["dur"] for ev in reps)
    else:
        wall_us = max((e["ts"] + e["dur"] for e in events), default=0) - min(
            (e["ts"] for e in events), default=0
        )
    device = [ev for ev in events if DEVICE_RE.search(ev["process"])]
    on_streams = [ev for ev in device if STREAM_RE.search(ev["thread"])]
    kernel_lines = "Stream*"
    if device and not on_streams:
        on_streams = [ev for ev in device if not DERIVED_RE.search(ev["thread"])]
        kernel_lines = "every device line but the derived ones (no Stream* line found)"
    copies = [ev for ev in on_streams if MEMCPY_RE.search(ev["name"])]
    kernels = [ev for ev in on_streams if not MEMCPY_RE.search(ev["name"])]
    d2h = [ev for ev in copies if D2H_RE.search(ev["name"]) or D2H_RE.search(str(ev["args"]))]
    host = [ev for ev in events if not DEVICE_RE.search(ev["process"])]
    syncs = [ev for ev in host if SYNC_RE.search(ev["name"])]
    d2h_calls = [ev for ev in host if HOST_D2H_CALL_RE.search(ev["name"])]

    def per_step(n):
        return None if not steps else n / steps

    summary = {
        "trace_meta": meta,
        "physics_steps_traced": steps,
        "repetitions_found": len(reps),
        "wall_ms": wall_us / 1e3,
        "device_trace": bool(device),
        "device_lines": dict(collections.Counter(ev["thread"] for ev in device).most_common(12)),
    }
    if device:
        kernel_us = sum(ev["dur"] for ev in kernels)
        summary.update(
            kernel_lines=kernel_lines,
            kernels=len(kernels),
            kernels_per_step=per_step(len(kernels)),
            kernel_ms=kernel_us / 1e3,
            kernel_fraction_of_wall=kernel_us / wall_us if wall_us else None,
            mean_kernel_us=kernel_us / len(kernels) if kernels else None,
            memcpy_events=len(copies),
            memcpy_names=dict(collections.Counter(ev["name"] for ev in copies).most_common(8)),
            d2h_copies=len(d2h),
            d2h_copies_per_step=per_step(len(d2h)),
            host_syncs=len(syncs),
            host_syncs_per_step=per_step(len(syncs)),
            host_d2h_calls=len(d2h_calls),
            host_d2h_calls_per_step=per_step(len(d2h_calls)),
            top_kernels=_top(kernels, top),
        )
    else:
        ops = [ev for ev in host if not HOST_SKIP_RE.search(ev["name"])]
        summary.update(
            note="no device plane (a CPU run): the host's events are summarised instead",
            host_events=len(ops),
            host_events_per_step=per_step(len(ops)),
            host_threads=dict(collections.Counter(ev["thread"] for ev in ops).most_common(8)),
            top_host_events=_top(ops, top),
        )
    return summary


def _print(summary: dict, source: Path) -> None:
    print(f"trace: {source}")
    keys = [k for k in summary if not k.startswith("top_") and k not in ("trace_meta",)]
    for key in keys:
        value = summary[key]
        print(f"  {key}: {round(value, 4) if isinstance(value, float) else value}")
    table = summary.get("top_kernels") or summary.get("top_host_events") or []
    print(f"  {'count':>7} {'total ms':>10}  name")
    for row in table:
        print(f"  {row['count']:>7} {row['total_ms']:>10.3f}  {row['name'][:110]}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile_dir", type=Path)
    parser.add_argument("--json", type=Path, help="also write the summary here")
    parser.add_argument("--top", type=int, default=15, help="how many of the longest to list")
    args = parser.parse_args(argv)
    meta_files = _find(args.profile_dir, "profile_meta.json")
    meta = json.loads(meta_files[-1].read_text()) if meta_files else {}
    try:
        events, source = load(args.profile_dir)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    summary = summarise(events, meta, args.top)
    summary["source"] = str(source)
    _print(summary, source)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
