#!/usr/bin/env python3
"""Prints the workspace's crate dependency graph (normal dependencies between workspace
crates, dev-dependencies left out) as the indented list ARCHITECTURE.md carries.

usage: python3 scripts/crate-graph.py   (from the repository root; runs `cargo metadata`)
"""
import json
import subprocess

meta = json.loads(subprocess.check_output(
    ["cargo", "metadata", "--format-version", "1", "--no-deps"]))
members = {p["name"]: p for p in meta["packages"]}
edges = {}
for name, p in members.items():
    deps = sorted({d["name"] for d in p["dependencies"]
                   if d["name"] in members and d.get("kind") in (None, "normal", "build")})
    edges[name] = deps
for name in sorted(edges):
    deps = edges[name]
    print(f"{name:<28} → {', '.join(deps) if deps else '(none)'}")
