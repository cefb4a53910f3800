"""Regenerate shared/wire/messages/handmap_pb2.py(.pyi) from handmap.proto with the protoc bundled in grpcio-tools.

The generated files are committed so that users need no compiler; tests/test_messages.py fails when they are
stale. `generate(out_dir)` is what that test calls, into a temporary folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

MESSAGES = Path(__file__).resolve().parents[1] / "shared" / "wire" / "messages"
PROTO = "handmap.proto"


def generate(out_dir: Path) -> None:
    from grpc_tools import protoc

    code = protoc.main(
        ["protoc", f"-I{MESSAGES}", f"--python_out={out_dir}", f"--pyi_out={out_dir}", str(MESSAGES / PROTO)]
    )
    if code != 0:
        raise SystemExit(f"protoc failed with exit code {code}")


if __name__ == "__main__":
    generate(MESSAGES)
    print(f"generated {MESSAGES / 'handmap_pb2.py'}", file=sys.stderr)
