"""Two output folders of ``vehrecon reconstruct`` compared file by file, apart from wall times.

The frame JSON files carry ``timings`` (seconds measured while the frame ran), so they differ
between two runs of the same settings; so do the manifests' hashes of those JSON files. Every
other byte must agree: labels, vehicle records, meshes, pictures, the rest of each JSON, the
fingerprint, ``failures.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

#: Files of a run folder that describe the run, not its frames' results.
RUN_FILES = ("config.toml", "run.json", "failures.json")


def run_tree(out: str | Path) -> dict[str, bytes]:
    """Every file under ``out`` (relative path -> bytes), timings taken out of the frame JSON
    and the JSON files' hashes out of the manifests."""
    out = Path(out)
    files = {}
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        relative = path.relative_to(out).as_posix()
        data = path.read_bytes()
        if relative.startswith("json/"):
            document = json.loads(data)
            document.pop("timings", None)
            data = json.dumps(document, sort_keys=True).encode()
        elif relative.startswith("manifest/"):
            document = json.loads(data)
            document["files"] = {
                k: v for k, v in document.get("files", {}).items() if not k.startswith("json/")
            }
            data = json.dumps(document, sort_keys=True).encode()
        files[relative] = data
    return files


def tree_differences(a: str | Path, b: str | Path) -> list[str]:
    """One line per file that is only in one folder or differs (empty: the same results)."""
    left, right = run_tree(a), run_tree(b)
    lines = [f"only in {a}: {k}" for k in sorted(set(left) - set(right))]
    lines += [f"only in {b}: {k}" for k in sorted(set(right) - set(left))]
    lines += [f"differs: {k}" for k in sorted(set(left) & set(right)) if left[k] != right[k]]
    return lines
