"""The library's layers, lowest first, and a test that every import goes down or sideways.

A module may import modules of its own layer or below, never above: the base knows nothing
of transport, the pure cores nothing of processes, a flight nothing of the studies that fly
it, and nothing below the command line imports it. Adding an upward import fails here with
its name; if the import is right, the declaration below is what to change, in review.
"""

from __future__ import annotations

import ast

from test_cores import _imports, _modules

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base: errors, messages, the registry, profiles", (
        "rig", "rig.errors", "rig.geometry", "rig.jit", "rig.sysinfo", "rig.clock", "rig.seqgate",
        "rig.mcap_lean", "rig.config", "rig.checks", "rig.messages", "rig.registry",
        "rig.profile", "rig.scenario", "rig.paths", "rig.schedstat", "rig.linkcheck")),
    ("pure cores: plant, controllers, identification, MAVLink codec, verdicts, scene", (
        "rig.physics", "rig.control", "rig.sysid.embedding", "rig.sysid.model", "rig.sysid.dmdc",
        "rig.sysid.havokc", "rig.sysid.metrics", "rig.sysid.pareto", "rig.sysid.length",
        "rig.sysid.iddata", "rig.sysid", "rig.mavlink", "rig.viz.scene", "rig.viz.schemas",
        "rig.analysis.trace", "rig.analysis.metrics", "rig.analysis.runtime_metrics",
        "rig.analysis.verdict", "rig.analysis")),
    ("transport, recording, the cores' tick", (
        "rig.access", "rig.netconfig", "rig.inbox", "rig.badinput", "rig.bus", "rig.record",
        "rig.cores")),
    ("reading runs: extraction, summaries, identification workflow, views", (
        "rig.analysis.extract", "rig.analysis.plots", "rig.analysis.study_figures",
        "rig.sysid.data", "rig.sysid.ulog", "rig.sysid.workflow", "rig.summary", "rig.viz")),
    ("processes and schedulers", (
        "rig.node", "rig.nodeproc", "rig.watchdog", "rig.supervise", "rig.launch",
        "rig.lockstep")),
    ("flights", ("rig.models", "rig.fly", "rig.replay", "rig.warm")),
    ("studies and tools: sweeps, comparisons, benchmarks, fuzzing, results", (
        "rig.analysis.sweep", "rig.analysis.sweep_exec", "rig.analysis.sweep_progress",
        "rig.analysis.sweep_run", "rig.analysis.compare", "rig.bench_floor", "rig.bench",
        "rig.fuzz", "rig.results", "rig.margin", "rig.benchprocs")),
    ("the command line", ("rig.commands", "rig.cli", "rig.__main__")),
    ("node processes", ("nodes",)),
)


def layer_of(mod: str) -> int:
    """The layer of the longest declared prefix of `mod` (a module, or a package it is in)."""
    best, depth = -1, -1
    for i, (_name, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            # "rig" is the package's own __init__ only, or every module would have a layer
            if (mod == p or (p != "rig" and mod.startswith(p + "."))) and p.count(".") > depth:
                best, depth = i, p.count(".")
    return best


def test_every_module_has_a_layer() -> None:
    missing = [m for m in _modules() if layer_of(m) < 0]
    assert not missing, f"declare these in tests/test_layers.py LAYERS: {missing}"


def test_imports_go_down_the_declared_layers() -> None:
    up = []
    for mod, path in _modules().items():
        top, local = _imports(ast.parse(path.read_text()), mod, path.name == "__init__.py")
        for target in top | set(local):
            t = next((m for m in (target, target.rsplit(".", 1)[0]) if m in _modules()), None)
            if t and t != mod and layer_of(t) > layer_of(mod):
                up.append(f"{mod} ({LAYERS[layer_of(mod)][0].split(':')[0]}) -> {t} "
                          f"({LAYERS[layer_of(t)][0].split(':')[0]})")
    assert not up, "upward imports:\n" + "\n".join(sorted(set(up)))
