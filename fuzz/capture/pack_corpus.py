#!/usr/bin/env python3
"""Pack a minimised fuzz corpus into a few committed files (`cov_NNN`).

libFuzzer's `-merge=1` keeps hundreds of tiny inputs; committing them one per file would bury
the repository in files. All three input formats are sequences (records, chunks, a stream), so
inputs concatenate into one input that covers close to the union of their paths; this packs the
inputs of SRC no larger than MAX_INPUT bytes, smallest first, into files of at most LIMIT bytes.
Plant inputs (op byte + stream) are grouped by their seal bit and keep one op byte per file.

    python3 fuzz/capture/pack_corpus.py SRC DST {gcs,hil,plant} [LIMIT=6000] [MAX_INPUT=2500]

Seeds (`capture_*`) and regression inputs (`every_*`) in SRC are skipped. See fuzz/README.md.
"""
import os
import sys


def main():
    src, dst, kind = sys.argv[1], sys.argv[2], sys.argv[3]
    limit = int(sys.argv[4]) if len(sys.argv) > 4 else 6000
    max_input = int(sys.argv[5]) if len(sys.argv) > 5 else 2500
    os.makedirs(dst, exist_ok=True)
    names = [f for f in os.listdir(src) if not f.startswith(("capture_", "every_"))]
    files = sorted((os.path.getsize(os.path.join(src, f)), f) for f in names)
    groups = {}
    for size, f in files:
        if size > max_input:
            continue
        with open(os.path.join(src, f), "rb") as fh:
            data = fh.read()
        if kind == "plant":
            if not data:
                continue
            key, body = data[0] & 1, data[1:]
        else:
            key, body = 0, data
        groups.setdefault(key, []).append(body)
    n = 0

    def emit(key, body):
        nonlocal n
        out = (bytes([key]) + body) if kind == "plant" else body
        with open(os.path.join(dst, f"cov_{n:03d}"), "wb") as fh:
            fh.write(out)
        n += 1

    for key, bodies in sorted(groups.items()):
        cur = b""
        for b in bodies:
            if cur and len(cur) + len(b) > limit:
                emit(key, cur)
                cur = b""
            cur += b
        if cur:
            emit(key, cur)
    print(f"{n} files in {dst}")


if __name__ == "__main__":
    main()
