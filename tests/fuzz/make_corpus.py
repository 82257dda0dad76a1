#!/usr/bin/python3
# SPDX-License-Identifier: MIT
# Regenerates the seed corpora of tests/fuzz/corpus/ from the project's own writers: a short `gripforce sim`
# recording (candump lines, and the cycle engine's records), `gripforce train` models, config/gripforced.toml;
# plus the edge cases written out below. Usage: tests/fuzz/make_corpus.py BUILD/tools/gripforce
# The output is committed; rerun it when a format changes (docs/testing.md "Fuzzing").
import pathlib
import shutil
import struct
import subprocess
import sys
import tempfile

HERE = pathlib.Path(__file__).resolve().parent
CORPUS = HERE / "corpus"
SOURCE = HERE.parent.parent

# tests/fuzz/cycle_engine_fuzz.cpp's record: clock step [50 us], kind byte, 16-bit ID, 8 data bytes.
CLOCK_STEP_US = 50
TICK = 0x80
EXTENDED = 0x40
REMOTE = 0x20
FD = 0x10


def write(target, name, data):
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())


def parse_line(line):
    stamp, _iface, frame = line.split()
    seconds, micros = stamp.strip("()").split(".")
    ident, payload = frame.split("#", 1)
    return int(seconds) * 1_000_000 + int(micros), int(ident, 16), bytes.fromhex(payload)


def record(step_us, ident, payload, kind=0):
    steps = min(255, max(0, step_us // CLOCK_STEP_US))
    return struct.pack("<BBH8s", steps, kind | len(payload), ident & 0xFFFF, payload.ljust(8, b"\0"))


def engine_records(lines):
    out, previous = [], None
    for line in lines:
        t, ident, payload = parse_line(line)
        out.append(record(0 if previous is None else t - previous, ident, payload))
        previous = t
    return out


def main():
    gripforce = pathlib.Path(sys.argv[1]).resolve()
    if CORPUS.exists():
        shutil.rmtree(CORPUS)
    with tempfile.TemporaryDirectory() as tmp:
        log = pathlib.Path(tmp) / "sim.log"
        subprocess.run([gripforce, "sim", "--duration-s", "0.5", "-o", log], check=True, stdout=subprocess.DEVNULL)
        lines = log.read_text().splitlines()

        # candump_line: one line per frame kind of the recording, and the forms the parser must handle.
        for i, line in enumerate(lines[:5]):
            write("candump_line", f"sim_{i}", line + "\n")
        for name, text in {
            "extended": "(1700000000.000001) can0 1ABCDEF0#11\n",
            "remote": "(1700000000.000002) can0 123#R\n",
            "remote_dlc": "(1700000000.000003) can0 123#R4\n",
            "error": "(1700000000.000004) can0 20000040#0000000000000000\n",
            "fd": "(1700000000.000005) can0 123##1AABBCCDDEEFF0011\n",
            "crlf": "(1700000000.000006) vcan0 110#0102030405060708\r\n",
            "direction": "(1700000000.000007) vcan0 110#0102 R\n",
            "empty_data": "(0.000000) a 7FF#",
            "dropcount": "DROPCOUNT: dropped 3 CAN frame(s) on 'vcan0' socket (total drops 3)\n",
        }.items():
            write("candump_line", name, text)

        # cycle_engine: 20 ms of the recording, and it with the faults of issue 15 injected.
        recs = engine_records(lines[:100])
        write("cycle_engine", "clean", b"".join(recs))
        write("cycle_engine", "duplicate", b"".join(recs[:12] + [recs[11]] + recs[12:]))
        conflicting = record(0, 0x112, bytes.fromhex("2D4E0400D4F0E801"))
        write("cycle_engine", "conflicting", b"".join(recs[:12] + [conflicting] + recs[12:]))
        write("cycle_engine", "reordered", b"".join(recs[:10] + recs[15:10:-1] + recs[15:]))
        write("cycle_engine", "gap", b"".join(recs[:20] + [record(12_000, 0, b"", TICK)] * 10 + recs[20:]))
        junk = [record(0, 0x110, b"\1\2\3", 0), record(0, 0x110, b"", REMOTE),
                record(0, 0x110, bytes(8), FD | 9), record(0, 0x110, bytes(8), EXTENDED | 8)]
        write("cycle_engine", "junk", b"".join(recs[:10] + junk + recs[10:]))

        # gp_model (both targets): small GP2 and GP3 models, GP2 with the rest input, and the GP2 one cut short.
        for name, estimator, extra in (("gp2", "gp2", []), ("gp3", "gp3", []), ("gp2_rest", "gp2", ["--rest-input=torque:0.001"])):
            model = pathlib.Path(tmp) / f"{name}.gpm"
            subprocess.run([gripforce, "train", "--estimator", estimator, "--max-points", "6", "--hyper", "paper",
                            *extra, "-o", model, log], check=True, stdout=subprocess.DEVNULL)
            write("gp_model", name, model.read_bytes())
        gp2 = (CORPUS / "gp_model" / "gp2").read_bytes()
        write("gp_model", "gp2_truncated", gp2[: len(gp2) // 2])

    # daemon_config: the shipped file, an empty one, and one key per kind of value.
    write("daemon_config", "gripforced.toml", (SOURCE / "config" / "gripforced.toml").read_bytes())
    write("daemon_config", "empty", "")
    write("daemon_config", "keys", '[can]\ninterface = "vcan1"\n[loop]\ncontrol_period_us = 1000\n'
                                   '[realtime]\nrequired = false\n')
    write("daemon_config", "bad_value", "[loop]\ncontrol_period_us = -1\n")


main()
