#!/usr/bin/env bash
# Checks that the workspace's rust-version (Cargo.toml [workspace.package]) is at least the
# largest rust-version any resolved dependency declares, and that every member inherits it.
# Offline and about a second: it reads `cargo metadata` and builds nothing. (Library APIs newer
# than the rust-version are clippy's `incompatible_msrv` lint, which reads the same field.)
set -euo pipefail
cd "$(dirname "$0")/.."
meta=$(mktemp)
trap 'rm -f "$meta"' EXIT
cargo metadata --format-version 1 --offline > "$meta"
python3 - "$meta" <<'PY'
import json, sys, tomllib

meta = json.load(open(sys.argv[1]))
declared = tomllib.load(open("Cargo.toml", "rb"))["workspace"]["package"]["rust-version"]


def key(version):
    return tuple(int(x) for x in version.split("."))


members = set(meta["workspace_members"])
problems = []
for p in meta["packages"]:
    name, version, needs = p["name"], p["version"], p.get("rust_version")
    if p["id"] in members:
        manifest = tomllib.load(open(p["manifest_path"], "rb"))
        if manifest["package"].get("rust-version") != {"workspace": True}:
            problems.append(f"{name}: set rust-version.workspace = true")
    elif needs and key(needs) > key(declared):
        problems.append(f"{name} {version} needs Rust {needs}, the workspace declares {declared}")
for line in problems:
    print(f"msrv: {line}", file=sys.stderr)
if not problems:
    print(f"msrv: Rust {declared} covers every dependency")
sys.exit(1 if problems else 0)
PY
