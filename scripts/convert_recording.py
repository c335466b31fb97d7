"""Convert any recording mimic reads (NTU .skeleton, BVH, C3D, DeepMimic clip) to an NTU RGB+D .skeleton file."""

from __future__ import annotations

import argparse
import sys

from services.capture_replay.readers import read_recording, resample, write_ntu_skeleton
from services.capture_replay.readers.ntu import NTU_RATE_HZ
from shared.errors import RecordingError


def main(argv: list[str] | None = None) -> int:
    """Read ``input``, resample to 30 Hz unless already on the grid, write ``output``; 0 on success, 2 on a bad file."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("input", help="recording file, or deepmimic:<clip> (e.g. deepmimic:walk)")
    parser.add_argument("output", help="the .skeleton file to write")
    parser.add_argument("--body", type=int, default=None, help="NTU input only: the bodyID to convert")
    args = parser.parse_args(argv)
    if not args.output.endswith(".skeleton"):  # the only format written; another name would mislabel it
        print(f"convert_recording: {args.output}: writes NTU RGB+D .skeleton files only; name the output *.skeleton",
              file=sys.stderr)
        return 2
    try:
        seq = read_recording(args.input, body=args.body)
        if abs(seq.rate_hz - NTU_RATE_HZ) > 0.01 * NTU_RATE_HZ:
            seq = resample(seq, NTU_RATE_HZ)
        write_ntu_skeleton(seq, args.output)
    except RecordingError as exc:
        print(f"convert_recording: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the output: a missing folder, no permission, a full disk
        print(f"convert_recording: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"{args.input}: {len(seq)} frames, {seq.duration_s:.2f} s at {NTU_RATE_HZ:g} Hz, body {seq.body_id} -> {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
