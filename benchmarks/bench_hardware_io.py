"""Benchmark of the device I/O paths (SPEC 11): F/T frame latency and SCIP scan parsing.

- SensONE: the gen0 emulator writes 100 Hz frames into a pty; `SensONEReader` receives them in
  its thread. Reported: latency from the emulator's write to the reader's receive stamp (what
  the 100 Hz loop sees through `read_latest()`), and to a consumer woken by `wait_for_frame()`,
  p50/p99; the cost of one `read_latest()` call; the parser alone in frames per second.
- SCIP: one full UST-20LX MD scan (1081 beams, 3-character encoding) through the client's
  pipeline: split at LF LF, checksum every line, decode, convert to metres, build the
  `LaserScan`; p50/p99 per scan, for the whole message in one chunk and in 1460-byte segments.

The F/T emulator runs in a child process by default, as a real sensor is outside our process
(`--same-process` keeps it in, adding its GIL contention to the tail).

Run: `python benchmarks/bench_hardware_io.py [--seconds S] [--same-process] [--json]`.
Needs pyserial.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time

import numpy as np

from walker.core.messages import LaserScan
from walker.hardware.emulators.scip import (
    data_block,
    encode_ranges_mm,
    encode_value,
    line_checksum,
    synthetic_room,
)
from walker.hardware.emulators.sensone import SensONEEmulator, encode_frame
from walker.hardware.hokuyo import (
    ScipSplitter,
    decode_ranges,
    decode_scip,
    parse_message,
    ranges_to_metres,
)
from walker.hardware.sensone import Gen0StreamParser, SensONEReader


def percentiles_us(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e6
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "max_us": float(a.max()), "n": int(a.size)}


def _emulator_process(conn, stop, lifetime_s: float) -> None:
    emu = SensONEEmulator(force_n=(1.0, 2.0, 3.0), max_lifetime_s=lifetime_s)
    emu.record_write_times = True
    with emu:
        conn.send(emu.port)
        stop.wait(lifetime_s)
        conn.send(dict(emu.frames_written_at))


def bench_sensone(seconds: float, same_process: bool) -> dict[str, object]:
    """Frame latency; the emulator runs in its own process (like a real sensor) by default."""
    stamps: list[tuple[int, float, float]] = []  # (sensor timestamp, receive stamp, wake-up)
    if same_process:
        emu = SensONEEmulator(force_n=(1.0, 2.0, 3.0), max_lifetime_s=seconds + 10)
        emu.record_write_times = True
        emu.start()
        port = emu.port
    else:
        ctx = multiprocessing.get_context("spawn")
        conn, child = ctx.Pipe()
        stop = ctx.Event()
        proc = ctx.Process(target=_emulator_process, args=(child, stop, seconds + 10),
                           daemon=True)
        proc.start()
        port = conn.recv()
    try:
        with SensONEReader(port) as reader:
            seq = reader.wait_for_frame().sequence
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                sf = reader.wait_for_frame(seq, timeout_s=1.0)
                stamps.append((sf.frame.timestamp_us, sf.stamp_s, time.monotonic()))
                seq = sf.sequence
            n = 100_000
            t0 = time.perf_counter()
            for _ in range(n):
                reader.read_latest()
            read_cost = (time.perf_counter() - t0) / n
            counters = reader.counters()
    finally:
        if same_process:
            written_at = dict(emu.frames_written_at)
            emu.stop()
        else:
            stop.set()
            written_at = conn.recv()
            proc.join(timeout=5)
    # CLOCK_MONOTONIC is system-wide, so stamps from both processes compare directly.
    stamp_latency = [rx - written_at[ts] for ts, rx, _ in stamps if ts in written_at]
    wake_latency = [woke - written_at[ts] for ts, _, woke in stamps if ts in written_at]
    stream = b"".join(encode_frame(0, (1.0,) * 6, 10_000 * i, 25.0) for i in range(20_000))
    parser = Gen0StreamParser()
    t0 = time.perf_counter()
    for i in range(0, len(stream), 370):  # ten frames per chunk
        parser.feed(stream[i : i + 370])
    parse_rate = parser.frames / (time.perf_counter() - t0)
    return {
        "write_to_receive_stamp": percentiles_us(stamp_latency),
        "write_to_consumer_wakeup": percentiles_us(wake_latency),
        "read_latest_call_us": read_cost * 1e6,
        "parser_frames_per_s": parse_rate,
        "frames_ok": counters.frames_ok,
        "bad_frames": counters.bad_frames,
        "dropped_frames": counters.dropped_frames,
    }


def _scan_message(t_ms: int) -> bytes:
    values = encode_ranges_mm(synthetic_room())
    encoded = b"".join(encode_value(v, 3) for v in values)
    stamp = encode_value(t_ms, 4)
    return (b"MD0000108001000\n99b\n" + stamp + line_checksum(stamp) + b"\n" + data_block(encoded)
            + b"\n")


def _pipeline(splitter: ScipSplitter, chunks: list[bytes]) -> LaserScan:
    scan = None
    for chunk in chunks:
        for raw in splitter.feed(chunk):
            msg = parse_message(raw)
            decode_scip(msg.lines[0])
            ranges = decode_ranges(b"".join(msg.lines[1:]))
            scan = LaserScan(stamp_s=0.0, angle_min=-0.75 * math.pi,
                             angle_increment=math.pi / 720, range_min=0.06, range_max=20.0,
                             ranges=ranges_to_metres(ranges, 20, 20.0))
    assert scan is not None and scan.n_beams == 1081
    return scan


def bench_scip(repeats: int) -> dict[str, object]:
    message = _scan_message(12345)
    out: dict[str, object] = {"message_bytes": len(message)}
    for label, size in (("one_chunk", len(message)), ("tcp_segments_1460", 1460)):
        chunks = [message[i : i + size] for i in range(0, len(message), size)]
        splitter = ScipSplitter()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            _pipeline(splitter, chunks)
            times.append(time.perf_counter() - t0)
        out[label] = percentiles_us(times)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="F/T capture length, s")
    parser.add_argument("--repeats", type=int, default=2000, help="SCIP scans to parse")
    parser.add_argument("--same-process", action="store_true",
                        help="run the F/T emulator in this process (adds GIL contention)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    result = {"sensone": bench_sensone(args.seconds, args.same_process),
              "scip": bench_scip(args.repeats)}
    if args.json:
        print(json.dumps(result, indent=2))
        return
    ft = result["sensone"]
    print(f"SensONE over a pty, {ft['write_to_receive_stamp']['n']} frames at 100 Hz:")
    for key in ("write_to_receive_stamp", "write_to_consumer_wakeup"):
        p = ft[key]
        print(f"  {key:28s} p50 {p['p50_us']:7.1f} us  p99 {p['p99_us']:7.1f} us  "
              f"max {p['max_us']:7.1f} us")
    print(f"  read_latest() call           {ft['read_latest_call_us']:.3f} us")
    print(f"  parser alone                 {ft['parser_frames_per_s']:,.0f} frames/s")
    print(f"  counters: ok {ft['frames_ok']}, bad {ft['bad_frames']}, "
          f"dropped {ft['dropped_frames']}")
    sc = result["scip"]
    print(f"SCIP MD scan, 1081 beams, {sc['message_bytes']} bytes, parse to LaserScan:")
    for key in ("one_chunk", "tcp_segments_1460"):
        p = sc[key]
        print(f"  {key:28s} p50 {p['p50_us']:7.1f} us  p99 {p['p99_us']:7.1f} us")


if __name__ == "__main__":
    main()
