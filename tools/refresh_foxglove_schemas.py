"""Refresh ``gcf_mesh/recording/foxglove_schemas/`` from Foxglove's npm package.

Usage: ``python tools/refresh_foxglove_schemas.py [--version 2.1.0]`` (needs ``npm`` and
``node`` on PATH, and the npm registry).

``@foxglove/schemas`` publishes its JSON Schemas as one CommonJS module,
``dist/jsonschema/index.js`` (one export per schema, each self-contained); it ships no
``.json`` files. This script

1. fetches the package with ``npm pack @foxglove/schemas@VERSION`` (npm checks the tarball
   against the registry's ``integrity``, which the manifest records),
2. loads that module with ``node`` and writes each schema gcf-mesh records as
   ``JSON.stringify(schema, null, 2) + "\\n"`` to ``<Name>.json``: the form of Foxglove's own
   files (``schemas/jsonschema/<Name>.json`` of github.com/foxglove/foxglove-sdk), and
3. rewrites ``manifest.json``: the package, its version and integrity, the module's sha256
   and every file's sha256, which ``tests/unit/test_schemas.py`` checks.

Review the diff of the JSON files after a refresh: a field Foxglove now requires is a field
the recorder must write (the tests validate what it writes against these files).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import tarfile
import tempfile
from pathlib import Path

PACKAGE = "@foxglove/schemas"
MODULE = "package/dist/jsonschema/index.js"
NAMES = ("Log", "FrameTransforms", "SceneUpdate")  # the foxglove.* schemas gcf-mesh records
OUT = Path(__file__).resolve().parents[1] / "gcf_mesh" / "recording" / "foxglove_schemas"

# Prints {name: JSON.stringify(schema, null, 2) + "\n"} for the module and names in argv.
_DUMP = """
const schemas = require(process.argv[1]);
const out = {};
for (const name of process.argv.slice(2)) {
  if (!(name in schemas)) throw new Error("no schema " + name);
  out[name] = JSON.stringify(schemas[name], null, 2) + "\\n";
}
process.stdout.write(JSON.stringify(out));
"""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def refresh(version: str, out: Path = OUT) -> dict[str, object]:
    """Fetch ``PACKAGE@version``, write the schema files and the manifest to ``out``; returns
    the manifest."""
    with tempfile.TemporaryDirectory() as tmp:
        packed = subprocess.run(
            ["npm", "pack", f"{PACKAGE}@{version}", "--json", "--pack-destination", tmp],
            capture_output=True,
            text=True,
            check=True,
            cwd=tmp,
        )
        (info,) = json.loads(packed.stdout)
        with tarfile.open(Path(tmp) / info["filename"]) as tar:
            member = tar.extractfile(MODULE)
            if member is None:
                raise SystemExit(f"{info['filename']} has no {MODULE}")
            module = member.read()
        script = Path(tmp) / "index.js"
        script.write_bytes(module)
        dumped = subprocess.run(
            ["node", "-e", _DUMP, str(script), *NAMES],
            capture_output=True,
            text=True,
            check=True,
        )
    texts: dict[str, str] = json.loads(dumped.stdout)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name in NAMES:
        data = texts[name].encode()
        (out / f"{name}.json").write_bytes(data)
        files[f"{name}.json"] = _sha256(data)
    manifest: dict[str, object] = {
        "package": PACKAGE,
        "version": info["version"],
        "integrity": info["integrity"],
        "module": MODULE.removeprefix("package/"),
        "module_sha256": _sha256(module),
        "form": 'JSON.stringify(schema, null, 2) + "\\n" of each export of the module',
        "files": files,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--version", default="2.1.0", help="version of @foxglove/schemas")
    args = parser.parse_args()
    manifest = refresh(args.version)
    print(json.dumps(manifest, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
