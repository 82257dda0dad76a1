#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Per-cycle latency from `candump -L -d` captures (tests/bench/latency_bench.sh, docs/performance.md).

  latency_analyse.py --cycles N NAME=CAPTURE [NAME=CAPTURE ...]

A cycle is the 4 motor frames 0x110..0x113 with one sequence number (byte 6), seen in capture order; its
latency is the kernel timestamp of the later of the two force frames 0x210/0x211 with that sequence number
(byte 4) minus the kernel timestamp of the last of its 4 motor frames. Sequence numbers wrap at 256, so a
force frame belongs to the most recent cycle with its number. Everything that is not a clean pair is counted:
cycles whose motor frames the capture lost, cycles without a full answer, cycles answered stale (flag bit1: the program gave up waiting; excluded
from the percentiles, counted as missing), extra force frames, and the
capture socket's own drop count (candump -d). The first NAME is the baseline of the ratio.
"""
import argparse
import math
import re
import sys

MOTOR_IDS = {0x110, 0x111, 0x112, 0x113}
FORCE_IDS = {0x210, 0x211}
LINE = re.compile(r"^\((\d+)\.(\d{6})\)\s+\S+\s+([0-9A-Fa-f]{3})#([0-9A-Fa-f]*)\s*$")
DROP = re.compile(r"total drops (\d+)")


def percentile(sorted_values, p):
    """Nearest-rank percentile (no interpolation): the smallest value with at least p % at or below it."""
    if not sorted_values:
        return float("nan")
    k = max(1, math.ceil(p / 100.0 * len(sorted_values)))
    return sorted_values[k - 1]


def analyse(path, expected_cycles):
    cycles = []  # [seq, motor_mask, last_motor_us, force_mask, last_force_us, stale]
    by_seq = {}  # seq -> index of the most recent cycle with it
    capture_drops = 0
    orphans = 0  # force frames with no cycle of their sequence number (yet), or repeated within a cycle
    malformed = 0
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            m = DROP.search(line)
            if m:
                capture_drops = max(capture_drops, int(m.group(1)))
                continue
            m = LINE.match(line)
            if not m:
                if line.strip():
                    malformed += 1
                continue
            t_us = int(m.group(1)) * 1_000_000 + int(m.group(2))
            can_id = int(m.group(3), 16)
            data = bytes.fromhex(m.group(4))
            if len(data) != 8:
                malformed += 1
                continue
            if can_id in MOTOR_IDS:
                seq = data[6]
                bit = 1 << (can_id - 0x110)
                cur = cycles[-1] if cycles else None
                if cur is None or cur[0] != seq or cur[1] & bit:
                    cur = [seq, 0, 0, 0, 0, False]
                    cycles.append(cur)
                    by_seq[seq] = len(cycles) - 1
                cur[1] |= bit
                cur[2] = max(cur[2], t_us)
            elif can_id in FORCE_IDS:
                seq = data[4]
                idx = by_seq.get(seq)
                bit = 1 << (can_id - 0x210)
                if idx is None or cycles[idx][3] & bit:
                    orphans += 1
                    continue
                c = cycles[idx]
                c[3] |= bit
                c[4] = max(c[4], t_us)
                if data[5] & 0x02:
                    c[5] = True
    latencies = []
    motor_incomplete = unanswered = half_answered = stale = 0
    for seq, mmask, t_motor, fmask, t_force, is_stale in cycles:
        if mmask != 0xF:
            motor_incomplete += 1
            continue
        if fmask == 0:
            unanswered += 1
            continue
        if fmask != 0x3:
            half_answered += 1
            continue
        if is_stale:
            # Answered after the daemon's deadline as stale (bit1): not a latency of a complete cycle (the
            # last motor frame may even come after the answer). Counted as missing, never averaged in.
            stale += 1
            continue
        latencies.append(t_force - t_motor)
    latencies.sort()
    # Cycles sent but never seen at all (every motor frame lost by the capture) are missing from `cycles`.
    unseen = max(0, expected_cycles - len(cycles))
    return {
        "latencies": latencies,
        "cycles_seen": len(cycles),
        "unseen": unseen,
        "motor_incomplete": motor_incomplete,
        "unanswered": unanswered,
        "half_answered": half_answered,
        "stale_flag": stale,
        "orphan_force": orphans,
        "capture_drops": capture_drops,
        "malformed": malformed,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, required=True, help="cycles the sender sent")
    ap.add_argument("captures", nargs="+", help="NAME=CAPTURE (candump -L -d output); the first is the baseline")
    args = ap.parse_args()
    results = []
    for spec in args.captures:
        name, sep, path = spec.partition("=")
        if not sep:
            sys.exit(f"latency_analyse: expected NAME=CAPTURE, got '{spec}'")
        results.append((name, analyse(path, args.cycles)))

    print(f"cycles sent: {args.cycles}; latency = last motor frame -> second force frame, kernel timestamps [us]")
    hdr = f"{'program':<12} {'n':>7} {'p50':>7} {'p99':>7} {'p99.9':>7} {'max':>7}   missing (of {args.cycles})"
    print(hdr)
    for name, r in results:
        lat = r["latencies"]
        missing = args.cycles - len(lat)
        print(f"{name:<12} {len(lat):>7} {percentile(lat, 50):>7} {percentile(lat, 99):>7} "
              f"{percentile(lat, 99.9):>7} {(lat[-1] if lat else float('nan')):>7}   {missing} "
              f"({100.0 * missing / args.cycles:.2f} %)")
    print("where the missing cycles went (capture = lost by candump, program = not answered):")
    for name, r in results:
        print(f"  {name}: capture never saw the cycle {r['unseen']}, capture lost motor frames "
              f"{r['motor_incomplete']}, no force frame {r['unanswered']}, one force frame only "
              f"{r['half_answered']}, answered stale {r['stale_flag']}; candump socket drops "
              f"{r['capture_drops']}; unmatched force frames {r['orphan_force']}; unparsed lines {r['malformed']}")
    if len(results) >= 2 and results[0][1]["latencies"]:
        base = percentile(results[0][1]["latencies"], 50)
        for name, r in results[1:]:
            if not r["latencies"]:
                continue
            med = percentile(r["latencies"], 50)
            print(f"median {name} - {results[0][0]} = {med - base} us; ratio {name}/{results[0][0]} = "
                  f"{med / base:.2f}x" if base else f"median {name} - {results[0][0]} = {med - base} us")
    if any(not r["latencies"] for _, r in results):
        sys.exit("latency_analyse: a program answered no cycle")


if __name__ == "__main__":
    main()
